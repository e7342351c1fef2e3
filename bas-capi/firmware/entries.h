/* The blobs and states the C firmware decides: entries.c is generated from
 * firmware/blobs/manifest.txt by tests/tests/it/firmware_parity.rs (states as exact f32
 * bits, parsed by Rust as the Rust firmware's build.rs does). */
#ifndef BAS_FW_ENTRIES_H
#define BAS_FW_ENTRIES_H

#include <stddef.h>
#include <stdint.h>

struct entry {
    const char *name;      /* name in the manifest */
    const uint8_t *blob;   /* the blob, in flash */
    size_t blob_len;
    uint32_t dim;          /* state dimension */
    const float *states;   /* n_states rows of dim values */
    uint32_t n_states;
};

extern const struct entry ENTRIES[];
extern const size_t N_ENTRIES;

#endif
