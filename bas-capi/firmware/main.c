/*
 * The C firmware: bas-capi from C on an emulated Cortex-M4F (QEMU mps2-an386), the C
 * twin of the Rust firmware (firmware/src/main.rs). For every blob of
 * firmware/blobs/manifest.txt (entries.c, generated from it by
 * tests/tests/it/firmware_parity.rs) it places a controller, decides every committed state
 * with an unlimited budget through the DWT (bas_decide_dwt) and with the budget for 3
 * queries through the cost model's counter (bas_decide_modelled), and prints the Rust
 * firmware's lines over semihosting:
 *
 *   FW <entries>
 *   B <blob> <name> <len>
 *   R <blob> <state> <mode> <bits> <queries> <truncated> <n> <a0> .. <an-1>
 *   S <blob> <bytes>          peak stack of the unlimited decision, bas_decide_dwt's frame on
 *   E <message>               a failure (exit status non-zero)
 *   DONE <decisions>
 *
 * Each unlimited decision is bracketed by two calls of bas_mark, whose address the
 * instruction-counting plugin (tools/qemu/insn_count.c) watches, as in the Rust firmware.
 *
 * Built with -DBAS_NO_DECIDE, it embeds and reads the same blobs and states without
 * calling the library, so that the difference in flash is the library's share.
 */
#include <stddef.h>
#include <stdint.h>

#include "bas.h"
#include "entries.h"
#include "semihost.h"

#define PAINT_BYTES (16u * 1024u)
#define PAINT 0xA5C35A3Cu

/* The marker the instruction-counting plugin watches (by this function's address). */
volatile uint32_t bas_mark_id;
void bas_mark(uint32_t id) __attribute__((noinline));
void bas_mark(uint32_t id) { bas_mark_id = id; }

/* One output line, written with one semihosting call. */
struct line {
    char buf[256];
    size_t len;
};

static void put_str(struct line *l, const char *s)
{
    while (*s && l->len < sizeof l->buf) {
        l->buf[l->len++] = *s++;
    }
}

static void put_u32(struct line *l, uint32_t v)
{
    char tmp[10];
    size_t n = 0;
    do {
        tmp[n++] = (char)('0' + v % 10u);
        v /= 10u;
    } while (v);
    while (n && l->len < sizeof l->buf) {
        l->buf[l->len++] = tmp[--n];
    }
}

static void put_hex8(struct line *l, uint32_t v)
{
    static const char digits[] = "0123456789abcdef";
    int shift;
    for (shift = 28; shift >= 0 && l->len < sizeof l->buf; shift -= 4) {
        l->buf[l->len++] = digits[(v >> shift) & 0xFu];
    }
}

static void emit(struct line *l)
{
    put_str(l, "\n");
    semihost_write(l->buf, l->len);
}

#ifndef BAS_NO_DECIDE

static void fail(const char *what, const char *name, int code)
{
    struct line l = {{0}, 0};
    put_str(&l, "E ");
    put_str(&l, what);
    put_str(&l, " ");
    put_str(&l, name);
    put_str(&l, ": ");
    put_u32(&l, (uint32_t)code);
    put_str(&l, " ");
    put_str(&l, bas_strerror(code));
    emit(&l);
}

static uint32_t bits_of(float f)
{
    union {
        float f;
        uint32_t u;
    } pun;
    pun.f = f;
    return pun.u;
}

static void print_decision(uint32_t bi, uint32_t si, const char *mode, const bas_decision *d)
{
    struct line l = {{0}, 0};
    uint32_t i;
    put_str(&l, "R ");
    put_u32(&l, bi);
    put_str(&l, " ");
    put_u32(&l, si);
    put_str(&l, " ");
    put_str(&l, mode);
    put_str(&l, " ");
    put_u32(&l, d->bits);
    put_str(&l, " ");
    put_u32(&l, d->queries);
    put_str(&l, " ");
    put_u32(&l, d->truncated ? 1u : 0u);
    put_str(&l, " ");
    put_u32(&l, d->n_actions);
    for (i = 0; i < d->n_actions && i < BAS_MAX_ACTIONS; i++) {
        put_str(&l, " ");
        put_hex8(&l, bits_of(d->action[i]));
    }
    emit(&l);
}

static uint32_t read_msp(void)
{
    uint32_t sp;
    __asm__ volatile("mrs %0, msp" : "=r"(sp));
    return sp;
}

/* One marked, unlimited decision; *stack is the stack it used, in bytes. */
__attribute__((noinline)) static bas_status measured(bas_controller *ctl, const float *state,
                                                     size_t dim, uint32_t mark,
                                                     bas_decision *d, uint32_t *stack)
{
    const uint32_t sp = read_msp();
    const uint32_t bottom = (sp - PAINT_BYTES) & ~3u;
    uint32_t p;
    bas_status st;
    /* Everything below the stack pointer is free (no interrupts are enabled). */
    for (p = bottom; p < (sp & ~3u); p += 4) {
        *(volatile uint32_t *)p = PAINT;
    }
    bas_mark(mark);
    st = bas_decide_dwt(ctl, state, dim, BAS_UNLIMITED, d);
    bas_mark(mark + 1);
    p = bottom;
    while (p < sp && *(volatile uint32_t *)p == PAINT) {
        p += 4;
    }
    *stack = sp - p;
    return st;
}

/* The controller's memory; one at a time, as in the Rust firmware. */
static bas_controller_storage controller_mem;

/* Decides every state of one entry; the number of decisions, or -1 on failure. */
static int run_entry(uint32_t bi, const struct entry *e, uint32_t *mark)
{
    bas_controller *ctl = NULL;
    bas_policy_info info;
    bas_decision d;
    bas_status st;
    uint32_t si, peak = 0, stack = 0;
    int n = 0;
    struct line l = {{0}, 0};

    st = bas_controller_init(&controller_mem, sizeof controller_mem, e->blob, e->blob_len, &ctl);
    if (st != BAS_OK) {
        fail("load", e->name, st);
        return -1;
    }
    if (bas_controller_info(ctl, &info) != BAS_OK || info.state_dim != e->dim) {
        fail("state dimension of", e->name, (int)info.state_dim);
        return -1;
    }
    put_str(&l, "B ");
    put_u32(&l, bi);
    put_str(&l, " ");
    put_str(&l, e->name);
    put_str(&l, " ");
    put_u32(&l, (uint32_t)e->blob_len);
    emit(&l);
    for (si = 0; si < e->n_states; si++) {
        const float *state = e->states + (size_t)si * e->dim;
        st = measured(ctl, state, e->dim, *mark, &d, &stack);
        *mark += 2;
        if (st != BAS_OK) {
            fail("decide", e->name, st);
            return -1;
        }
        print_decision(bi, si, "u", &d);
        if (stack > peak) {
            peak = stack;
        }
        st = bas_decide_modelled(ctl, state, e->dim, bas_budget_for(ctl, 3), &d);
        if (st != BAS_OK) {
            fail("decide (budget)", e->name, st);
            return -1;
        }
        print_decision(bi, si, "b3", &d);
        n += 2;
    }
    l.len = 0;
    put_str(&l, "S ");
    put_u32(&l, bi);
    put_str(&l, " ");
    put_u32(&l, peak);
    emit(&l);
    return n;
}

#else /* BAS_NO_DECIDE */

/* Without the library: the blobs and states are still embedded and read. */
static int run_entry(uint32_t bi, const struct entry *e, uint32_t *mark)
{
    struct line l = {{0}, 0};
    uint32_t sum = 0, st = 0;
    size_t i;
    (void)mark;
    for (i = 0; i < e->blob_len; i++) {
        sum += e->blob[i];
    }
    for (i = 0; i < (size_t)e->n_states * e->dim; i++) {
        union {
            float f;
            uint32_t u;
        } pun;
        pun.f = e->states[i];
        st ^= pun.u;
    }
    put_str(&l, "B ");
    put_u32(&l, bi);
    put_str(&l, " ");
    put_str(&l, e->name);
    put_str(&l, " ");
    put_u32(&l, (uint32_t)e->blob_len);
    put_str(&l, " ");
    put_hex8(&l, sum);
    put_str(&l, " ");
    put_hex8(&l, st);
    emit(&l);
    return 0;
}

#endif /* BAS_NO_DECIDE */

int main(void)
{
    struct line l = {{0}, 0};
    uint32_t bi, mark = 2;
    int n;
    uint32_t total = 0;

#ifndef BAS_NO_DECIDE
    bas_dwt_enable();
    if (bas_controller_size() != BAS_CONTROLLER_SIZE ||
        bas_controller_align() != BAS_CONTROLLER_ALIGN) {
        fail("layout", "bas.h and libbas_capi.a disagree", (int)bas_controller_size());
        return 1;
    }
#endif
    put_str(&l, "FW ");
    put_u32(&l, (uint32_t)N_ENTRIES);
    emit(&l);
    /* Calibration pair: the instructions between two back-to-back marks. */
    bas_mark(0);
    bas_mark(1);
    for (bi = 0; bi < N_ENTRIES; bi++) {
        n = run_entry(bi, &ENTRIES[bi], &mark);
        if (n < 0) {
            return 1;
        }
        total += (uint32_t)n;
    }
    l.len = 0;
    put_str(&l, "DONE ");
    put_u32(&l, total);
    emit(&l);
    return 0;
}
