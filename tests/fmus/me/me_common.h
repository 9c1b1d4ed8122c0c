/* The project's own small Model Exchange test models (tests/me_fmus.py builds them with the
 * project's FMU builder, the glue's FMU_ME interface in zts_fmu/c/fmu_model.h). They are
 * written from the behaviour of the Modelica Association's Reference FMUs of the same names,
 * not from their code. Every model keeps its whole state in its FMI variables. */
#ifndef ME_COMMON_H
#define ME_COMMON_H

typedef struct {
    double next_event; /* the next time event [s] (Stair) */
} ModelPrivate;

#endif /* ME_COMMON_H */
