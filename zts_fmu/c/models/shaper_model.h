/* The zero-time-delay shaper FMU: its private state over the C core. */
#ifndef SHAPER_MODEL_H
#define SHAPER_MODEL_H

#include "ztd_core.h"

typedef struct {
    ztd_core core;  /* all the shaper's memory: fixed size, no heap */
    int prev_start; /* start at the previous communication point (edge detection) */
    int edge_taken; /* a move was started at the current communication point */
    int edge_ignored; /* a rising edge came while a move was running (a warning) */
} ModelPrivate;

#endif /* SHAPER_MODEL_H */
