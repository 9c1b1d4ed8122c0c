/* The interface between the shared FMI glue (fmu_glue.c) and one model.
 *
 * As in the Modelica Association's Reference FMUs, a model is a few callbacks over a
 * fixed-size state; the FMI state machine, status codes, logging, value-reference access
 * and drift-free time t = t0 + n h live once in the glue. The generated config.h (one per
 * FMU, written by zts_fmu/fmu from the variable table) supplies ModelVars (every
 * FMI variable), the variable table VARIABLES[], the value-reference index and the start
 * values; the model's own header supplies ModelPrivate (its state beyond the variables).
 *
 * Discrete-time contract (zts_fmu/blocks/contract.py): at t_n the importer sets the inputs u_n and
 * reads the outputs y_n = g(x_n, u_n); doStep advances x_{n+1} = f(x_n, u_n).
 */
#ifndef FMU_MODEL_H
#define FMU_MODEL_H

#include <stddef.h>
#include <stdint.h>

typedef enum { ZV_FLOAT64, ZV_INT32, ZV_BOOLEAN } zv_type;

typedef enum { ZV_PARAMETER, ZV_INPUT, ZV_OUTPUT, ZV_LOCAL, ZV_INDEPENDENT } zv_causality;

typedef enum { ZV_FIXED, ZV_TUNABLE, ZV_DISCRETE, ZV_CONTINUOUS } zv_variability;

/* One FMI variable: a scalar, or an array of count elements (FMI 3 array; FMI 2 name_1 ..
 * name_count with value references vr .. vr + count - 1). Booleans are stored as int. */
typedef struct {
    const char *name;
    unsigned int vr;
    zv_type type;
    zv_causality causality;
    zv_variability variability;
    size_t offset; /* into ModelVars */
    unsigned int count;
} zv_info;

/* Size of the message buffer a model fills when its parameters are invalid. */
#define FMU_MESSAGE_SIZE 256

#include "config.h"

/* Everything an FMU state snapshot copies: plain data, no pointers, so memcpy serialises. */
typedef struct {
    ModelVars v;
    ModelPrivate priv;
    int64_t n; /* steps since initialisation */
    double t0; /* start time [s] */
    /* What the last model_do_step found, reported by the glue through the importer's
     * logger and doStep's status: FMU_STEP_OK, or a warning (the step was taken, with a
     * correction the message names) or an error (the step's output is not trustworthy). */
    int step_status;
    char step_message[FMU_MESSAGE_SIZE];
    /* 1 when the importer set a variable since the last doStep (kept by the glue): a
     * model whose input answers an earlier request can tell a new answer from a held one */
    int inputs_set;
    double time; /* Model Exchange: the time the importer set [s] */
} ModelState;

enum { FMU_STEP_OK = 0, FMU_STEP_WARNING = 1, FMU_STEP_ERROR = 2 };

/* Validate the parameters in s->v and reset to the initial state, outputs valid.
 * Returns 0, or -1 with a sentence naming the bad value in msg. A model that corrects a
 * value (and goes on) sets step_status = FMU_STEP_WARNING with step_message naming it. */
int model_initialize(ModelState *s, char *msg, size_t size);

/* The fixed step h [s] (valid after a successful model_initialize). */
double model_step_size(const ModelState *s);

/* One step h with the inputs held: x_{n+1} = f(x_n, u_n), then the outputs at t_{n+1}.
 * The glue clears step_status before the call; a model may set it with step_message. */
void model_do_step(ModelState *s);

/* Recompute the direct-feedthrough outputs after inputs were set (no-op without any). */
void model_update_outputs(ModelState *s);

/* Check a state that came from outside (a deserialised FMU state) before it is used: with
 * initialised = 0 only the variables matter (they are checked at initialisation); with 1,
 * the model's own state must be what model_initialize makes of the state's parameters
 * (re-run into scratch) with its running fields in range. Returns 0, or -1 with a sentence
 * in msg; must not crash whatever the bytes. */
int model_check_state(const ModelState *s, int initialised, ModelState *scratch, char *msg,
                      size_t size);

#ifdef FMU_ME
/* Model Exchange models (config.h defines FMU_ME, N_STATES and N_EVENT_INDICATORS): the
 * importer integrates x' = f(t, x, u); model_do_step is not called. */
void model_get_states(const ModelState *s, double x[]);
void model_set_states(ModelState *s, const double x[]);
/* The derivatives at s->time, the states and inputs as they are. */
void model_derivatives(ModelState *s, double dx[]);
/* The event indicators (a sign change is a state event). */
void model_event_indicators(ModelState *s, double z[]);
/* An event at s->time: update the discrete states; set *terminate to ask for the end,
 * *next_time to the next time event (or leave *next_defined 0). */
void model_event_update(ModelState *s, int *terminate, int *next_defined, double *next_time);
#endif

#endif /* FMU_MODEL_H */
