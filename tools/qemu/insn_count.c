/*
 * insn_count: a QEMU TCG plugin that counts guest instructions between markers.
 *
 * SPDX-License-Identifier: GPL-2.0-or-later
 * (QEMU loads only plugins under a GPL-compatible licence; this file is a separate
 * development tool, not part of the runtime or the firmware.)
 *
 * Every executed guest instruction adds one to a counter (an inline add, so the count
 * is exact even when a translation block is left early). Every execution of the
 * instruction at the marker address (the first instruction of the firmware's
 * `bas_mark`) appends the counter's value to a list. At exit the plugin writes, one per
 * line, `I <k> <count>` for k = 0, 1, ... where count is the number of instructions
 * executed from mark 2k to mark 2k+1 (the first instruction of the first `bas_mark`
 * call included, that of the second excluded), then `T <total>` for the whole run.
 *
 * Arguments: addr=<hex address of bas_mark, Thumb bit ignored>, out=<file>, and
 * optionally prof=<file>: executions of every instruction address below 4 MiB over the
 * whole run, `<hex address> <count>` per line (for finding where the time goes), or with
 * marked=1 only inside the marked intervals (slower: a callback per instruction).
 *
 * Build: cc -shared -fPIC -O2 -o insn_count.so insn_count.c
 * Use:   qemu-system-arm ... -plugin ./insn_count.so,addr=0x...,out=counts.txt
 *
 * QEMU's Debian packages ship no plugin header, so the few declarations of the QEMU 7.2
 * plugin API (plugin API version 1) this file uses are written out below.
 */
#include <inttypes.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- QEMU 7.2 plugin API (subset) ---- */
#define PLUGIN_EXPORT __attribute__((visibility("default")))
typedef uint64_t qemu_plugin_id_t;
typedef struct qemu_info_t qemu_info_t; /* only passed through */
struct qemu_plugin_tb;
struct qemu_plugin_insn;
enum qemu_plugin_cb_flags { QEMU_PLUGIN_CB_NO_REGS = 0 };
enum qemu_plugin_op { QEMU_PLUGIN_INLINE_ADD_U64 = 0 };
typedef void (*tb_trans_cb)(qemu_plugin_id_t id, struct qemu_plugin_tb *tb);
typedef void (*vcpu_udata_cb)(unsigned int vcpu_index, void *userdata);
typedef void (*udata_cb)(qemu_plugin_id_t id, void *userdata);
void qemu_plugin_register_vcpu_tb_trans_cb(qemu_plugin_id_t id, tb_trans_cb cb);
size_t qemu_plugin_tb_n_insns(const struct qemu_plugin_tb *tb);
struct qemu_plugin_insn *qemu_plugin_tb_get_insn(const struct qemu_plugin_tb *tb,
                                                 size_t idx);
uint64_t qemu_plugin_insn_vaddr(const struct qemu_plugin_insn *insn);
void qemu_plugin_register_vcpu_insn_exec_cb(struct qemu_plugin_insn *insn,
                                            vcpu_udata_cb cb,
                                            enum qemu_plugin_cb_flags flags,
                                            void *userdata);
void qemu_plugin_register_vcpu_insn_exec_inline(struct qemu_plugin_insn *insn,
                                                enum qemu_plugin_op op, void *ptr,
                                                uint64_t imm);
void qemu_plugin_register_atexit_cb(qemu_plugin_id_t id, udata_cb cb, void *userdata);
PLUGIN_EXPORT int qemu_plugin_version = 1;
/* ---- end of API ---- */

static uint64_t count;      /* instructions executed so far (one vCPU) */
static uint64_t mark_addr;  /* address of the marker's first instruction */
static uint64_t *marks;     /* count at each marker execution */
static size_t n_marks, cap_marks;
static char out_path[4096] = "insn_count.txt";
/* Optional profile: executions per instruction address (code below PROF_LIMIT). */
#define PROF_LIMIT 0x400000u
static uint64_t *prof;
static char prof_path[4096];
/* With marked=1 the profile counts only instructions inside marked intervals. */
static bool prof_marked;

static void on_prof(unsigned int vcpu, void *udata)
{
    (void)vcpu;
    if (n_marks % 2 == 1) {
        ++*(uint64_t *)udata;
    }
}

static void on_mark(unsigned int vcpu, void *udata)
{
    (void)vcpu;
    (void)udata;
    if (n_marks == cap_marks) {
        cap_marks = cap_marks ? 2 * cap_marks : 1024;
        marks = realloc(marks, cap_marks * sizeof *marks);
        if (!marks) {
            fprintf(stderr, "insn_count: out of memory\n");
            exit(1);
        }
    }
    marks[n_marks++] = count;
}

static void on_translate(qemu_plugin_id_t id, struct qemu_plugin_tb *tb)
{
    (void)id;
    size_t n = qemu_plugin_tb_n_insns(tb);
    for (size_t i = 0; i < n; i++) {
        struct qemu_plugin_insn *insn = qemu_plugin_tb_get_insn(tb, i);
        /* The marker callback is registered first, so it sees the count before this
         * instruction's own add: each interval starts with the marker instruction. */
        if ((qemu_plugin_insn_vaddr(insn) & ~(uint64_t)1) == mark_addr) {
            qemu_plugin_register_vcpu_insn_exec_cb(insn, on_mark, QEMU_PLUGIN_CB_NO_REGS,
                                                   NULL);
        }
        qemu_plugin_register_vcpu_insn_exec_inline(insn, QEMU_PLUGIN_INLINE_ADD_U64,
                                                   &count, 1);
        uint64_t pc = qemu_plugin_insn_vaddr(insn);
        if (prof && pc < PROF_LIMIT && prof_marked) {
            qemu_plugin_register_vcpu_insn_exec_cb(insn, on_prof, QEMU_PLUGIN_CB_NO_REGS,
                                                   &prof[pc / 2]);
        } else if (prof && pc < PROF_LIMIT) {
            qemu_plugin_register_vcpu_insn_exec_inline(insn, QEMU_PLUGIN_INLINE_ADD_U64,
                                                       &prof[pc / 2], 1);
        }
    }
}

static void at_exit_write(qemu_plugin_id_t id, void *udata)
{
    (void)id;
    (void)udata;
    FILE *f = fopen(out_path, "w");
    if (!f) {
        fprintf(stderr, "insn_count: cannot write %s\n", out_path);
        return;
    }
    for (size_t k = 0; 2 * k + 1 < n_marks; k++) {
        fprintf(f, "I %zu %" PRIu64 "\n", k, marks[2 * k + 1] - marks[2 * k]);
    }
    fprintf(f, "M %zu\nT %" PRIu64 "\n", n_marks, count);
    fclose(f);
    if (prof) {
        FILE *g = fopen(prof_path, "w");
        if (!g) {
            fprintf(stderr, "insn_count: cannot write %s\n", prof_path);
            return;
        }
        for (uint64_t i = 0; i < PROF_LIMIT / 2; i++) {
            if (prof[i]) {
                fprintf(g, "%08" PRIx64 " %" PRIu64 "\n", 2 * i, prof[i]);
            }
        }
        fclose(g);
    }
}

PLUGIN_EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t *info,
                                      int argc, char **argv)
{
    (void)info;
    bool have_addr = false;
    for (int i = 0; i < argc; i++) {
        if (strncmp(argv[i], "addr=", 5) == 0) {
            mark_addr = strtoull(argv[i] + 5, NULL, 0) & ~(uint64_t)1;
            have_addr = true;
        } else if (strncmp(argv[i], "out=", 4) == 0) {
            snprintf(out_path, sizeof out_path, "%s", argv[i] + 4);
        } else if (strncmp(argv[i], "prof=", 5) == 0) {
            snprintf(prof_path, sizeof prof_path, "%s", argv[i] + 5);
            prof = calloc(PROF_LIMIT / 2, sizeof *prof);
            if (!prof) {
                return 1;
            }
        } else if (strcmp(argv[i], "marked=1") == 0) {
            prof_marked = true;
        } else {
            fprintf(stderr, "insn_count: unknown argument %s\n", argv[i]);
            return 1;
        }
    }
    if (!have_addr) {
        fprintf(stderr, "insn_count: need addr=<marker address>\n");
        return 1;
    }
    qemu_plugin_register_vcpu_tb_trans_cb(id, on_translate);
    qemu_plugin_register_atexit_cb(id, at_exit_write, NULL);
    return 0;
}
