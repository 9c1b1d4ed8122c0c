/* The FMU-state pool the FMI 2.0 and 3.0 glue share: a fixed number of snapshot slots
 * inside the instance (no heap after instantiation), and their serialisation (a magic word,
 * the state size, then the plain-data state). Only the glue includes this header; the
 * helpers return an index or a message, the glue turns that into its standard's status. */
#ifndef FMU_STATE_H
#define FMU_STATE_H

#include <string.h>

#include "fmu_model.h"

#define FMU_MAX_SNAPSHOTS 4

typedef struct {
    ModelState snap[FMU_MAX_SNAPSHOTS];
    int used[FMU_MAX_SNAPSHOTS];
} StatePool;

/* The slot a state handle points at, or -1 if it is none of this pool's live slots. */
static inline int pool_index(const StatePool *p, const void *state)
{
    int i;
    for (i = 0; i < FMU_MAX_SNAPSHOTS; i++) {
        if (state == (const void *)&p->snap[i]) {
            return p->used[i] ? i : -1;
        }
    }
    return -1;
}

/* A free slot, or -1 when all are in use. */
static inline int pool_free(const StatePool *p)
{
    int i;
    for (i = 0; i < FMU_MAX_SNAPSHOTS; i++) {
        if (!p->used[i]) {
            return i;
        }
    }
    return -1;
}

static inline size_t pool_serial_size(void)
{
    return 2 * sizeof(unsigned int) + sizeof(ModelState);
}

/* Write slot i into out[size]; NULL, or what is wrong. */
static inline const char *pool_serialize(const StatePool *p, int i, unsigned int magic,
                                         void *out, size_t size)
{
    unsigned int head[2];
    if (size < pool_serial_size()) {
        return "buffer too small";
    }
    head[0] = magic;
    head[1] = (unsigned int)sizeof(ModelState);
    memcpy(out, head, sizeof head);
    memcpy((unsigned char *)out + sizeof head, &p->snap[i], sizeof(ModelState));
    return NULL;
}

/* Check a serialised state of this FMU (before a slot is chosen); NULL, or what is wrong. */
static inline const char *pool_check_serial(unsigned int magic, const void *in, size_t size)
{
    unsigned int head[2];
    if (size != pool_serial_size()) {
        return "serialized state has the wrong size";
    }
    memcpy(head, in, sizeof head);
    if (head[0] != magic || head[1] != sizeof(ModelState)) {
        return "serialized state is not from this FMU";
    }
    return NULL;
}

/* Read a checked serialised state into slot i and mark it live. */
static inline void pool_deserialize(StatePool *p, int i, const void *in)
{
    memcpy(&p->snap[i], (const unsigned char *)in + 2 * sizeof(unsigned int), sizeof(ModelState));
    p->used[i] = 1;
}

#endif /* FMU_STATE_H */
