/* The FMI glue written once for FMI 2.0 and 3.0 (as the Reference FMUs' shared
 * co-simulation code): mode checks, logging, get/set by value reference, the FMU-state
 * functions, doStep's grid check and step loop. fmi2_glue.c and fmi3_glue.c only translate
 * their standard's types and names to these functions.
 *
 * Time and communication steps. The model moves on the fixed grid t_n = t0 + n h (h =
 * model_step_size, integer n, no accumulated sums). A communication step of any length H
 * from the communication point tc is taken exactly under zero-order hold:
 *   - the model takes every internal step that starts at a grid point t_n in [tc, tc + H)
 *     (grid points within FMU_GRID_TOL h of tc + H count as tc + H), each with the inputs
 *     held since tc, so an input set at tc is what the model samples at the next grid point;
 *   - outputs are piecewise constant between grid points: y = y_n on [t_n, t_n+1);
 *   - when tc + H falls between t_n and t_n+1 (a remainder), the model has already taken
 *     the step from t_n (its inputs were known at tc) and is one step ahead; until the
 *     communication time reaches t_n+1 the outputs stay y_n, inputs set meanwhile are
 *     held for the step from t_n+1, and the time variable reads the communication time.
 * So doStep(0, 1.5 h) twice equals doStep(0, h) three times when the inputs change only
 * at communication points on the grid, and an input set off the grid acts at the next grid
 * point (it would in a sampled controller, too).
 */
#ifndef FMU_GLUE_H
#define FMU_GLUE_H

#include <stddef.h>

#include "fmu_model.h"
#include "fmu_state.h"

/* FMI 2 and FMI 3 number these statuses alike. */
typedef enum { ZG_OK = 0, ZG_WARNING = 1, ZG_DISCARD = 2, ZG_ERROR = 3, ZG_FATAL = 4 } zg_status;

typedef enum {
    MODE_INSTANTIATED = 1,
    MODE_INIT = 2,
    MODE_EVENT = 4, /* FMI 3 only */
    MODE_STEP = 8,
    MODE_TERMINATED = 16,
    MODE_ERROR = 32,
    MODE_CONTINUOUS = 64 /* Model Exchange: continuous-time mode */
} zg_mode;

#define MODE_ANY 127

/* Slack when checking a communication point or step against the grid [steps]. */
#define FMU_GRID_TOL 1e-6

typedef struct zg_instance zg_instance;

/* Hands one message to the importer's logger (standard-specific). */
typedef void (*zg_emit)(const zg_instance *c, zg_status status, const char *category,
                        const char *text);

struct zg_instance {
    GlueState g;        /* everything an FMU state copies (fmu_state.h) */
    StatePool pool;     /* FMU-state snapshots */
    GlueState scratch;  /* a deserialised state while it is checked */
    ModelState check;   /* the model re-initialised from that state's parameters */
    ModelState ahead;   /* an ahead state's grid-point variables, checked as the model's */
    zg_emit emit;
    int modes_allowed;  /* the modes this standard has */
    char name[64];
    int logging_on;
    int event_mode_used;
};

/* Set up an instance the caller allocated (zeroed); start values loaded. */
void zg_init(zg_instance *c, const char *name, int logging_on, int event_mode_used,
             int modes_allowed, zg_emit emit);

zg_status zg_fail(zg_instance *c, const char *fn, const char *what);
void zg_log(const zg_instance *c, zg_status status, const char *category, const char *text);
int zg_check_mode(zg_instance *c, const char *fn, int allowed);
zg_status zg_set_debug_logging(zg_instance *c, const char *fn, int on, size_t n,
                               const char *const categories[]);

double zg_time(const zg_instance *c);
zg_status zg_setup(zg_instance *c, const char *fn, double start_time);
zg_status zg_enter_init(zg_instance *c, const char *fn);
zg_status zg_exit_init(zg_instance *c, const char *fn);
zg_status zg_terminate(zg_instance *c, const char *fn);
zg_status zg_reset(zg_instance *c, const char *fn);

/* Element-wise access: values is an array of the standard's C type for `type`, sized for
 * nvr scalars (FMI 2, arrays flat) or n_values elements (FMI 3, whole arrays). */
typedef enum { ZG_BOOL_CHAR, ZG_BOOL_INT } zg_bool_repr;
zg_status zg_get(zg_instance *c, const char *fn, const unsigned int vr[], size_t nvr,
                 zv_type type, void *values, size_t n_values, int whole_arrays,
                 zg_bool_repr bools);
zg_status zg_set(zg_instance *c, const char *fn, const unsigned int vr[], size_t nvr,
                 zv_type type, const void *values, size_t n_values, int whole_arrays,
                 zg_bool_repr bools);

zg_status zg_get_state(zg_instance *c, const char *fn, void **state);
zg_status zg_set_state(zg_instance *c, const char *fn, void *state);
zg_status zg_free_state(zg_instance *c, const char *fn, void **state);
zg_status zg_serialized_size(zg_instance *c, const char *fn, void *state, size_t *size);
zg_status zg_serialize(zg_instance *c, const char *fn, void *state, unsigned char *out,
                       size_t size);
zg_status zg_deserialize(zg_instance *c, const char *fn, const unsigned char *in, size_t size,
                         void **state);

zg_status zg_do_step(zg_instance *c, const char *fn, double tc, double h_comm);

#ifdef FMU_ME
/* Model Exchange (fmu_me.c): the importer integrates the model's continuous states; time
 * is what it sets, events are the model's (model_event_update). */
zg_status zg_me_set_time(zg_instance *c, const char *fn, double t);
zg_status zg_me_states(zg_instance *c, const char *fn, double x[], size_t nx, int set);
zg_status zg_me_derivatives(zg_instance *c, const char *fn, double dx[], size_t nx);
zg_status zg_me_event_indicators(zg_instance *c, const char *fn, double z[], size_t nz);
zg_status zg_me_nominals(zg_instance *c, const char *fn, double x[], size_t nx);
zg_status zg_me_enter_event_mode(zg_instance *c, const char *fn);
zg_status zg_me_update_discrete(zg_instance *c, const char *fn, int *more, int *terminate,
                                int *next_defined, double *next_time);
zg_status zg_me_enter_continuous(zg_instance *c, const char *fn);
zg_status zg_me_completed_step(zg_instance *c, const char *fn, int *enter_event,
                               int *terminate);
#endif

#endif /* FMU_GLUE_H */
