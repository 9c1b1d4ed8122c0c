/* The trivial pass-through FMU (the benchmark's baseline): no private state. */
#ifndef PASSTHROUGH_MODEL_H
#define PASSTHROUGH_MODEL_H

typedef struct {
    int unused; /* C99 has no empty structs */
} ModelPrivate;

#endif /* PASSTHROUGH_MODEL_H */
