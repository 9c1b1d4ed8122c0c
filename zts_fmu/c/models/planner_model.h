/* The rest-to-rest planner FMU: no state beyond its parameters. */
#ifndef PLANNER_MODEL_H
#define PLANNER_MODEL_H

#include "ztd_core.h"

typedef struct {
    ztd_params p; /* the profile's parameters, checked at initialisation */
} ModelPrivate;

#endif /* PLANNER_MODEL_H */
