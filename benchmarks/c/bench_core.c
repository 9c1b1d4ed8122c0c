/* Per-step cost of the C zero-time-delay core, exact and streaming forms.
 *
 * usage: bench_core STEPS REPEATS
 * Prints one line per form: "<form> <median ns per step> <min ns per step>".
 * The paper's SI shaper, h = 1 ms, quintic T = 1 s, t_acc = 0.2 s; moves are restarted
 * every 1200 steps so that every step shapes a moving profile, not the held end.
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "ztd_core.h"

static ztd_core core; /* large: static, as controller code would keep it */
static volatile double sink;

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int cmp(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static double run(int profile, long steps)
{
    ztd_params p;
    char msg[ZTD_MESSAGE_SIZE];
    long k;
    double t0, acc = 0.0;
    ztd_default_params(&p);
    p.profile = profile;
    if (ztd_init(&core, &p, msg, sizeof msg) != ZTD_OK) {
        fprintf(stderr, "%s\n", msg);
        exit(2);
    }
    ztd_start(&core);
    t0 = now_ns();
    for (k = 0; k < steps; k++) {
        /* a stand-in planner answer: the streaming form's cost does not depend on it */
        const double tau = core.out.tau_request;
        ztd_step(&core, tau, 1.0);
        acc += core.out.s;
        if (k % 1200 == 1199) {
            ztd_start(&core);
        }
    }
    sink = acc;
    return (now_ns() - t0) / (double)steps;
}

int main(int argc, char **argv)
{
    const char *names[] = {"streaming", "exact_quintic", "exact_trapezoid"};
    long steps = argc > 1 ? atol(argv[1]) : 2000000;
    int repeats = argc > 2 ? atoi(argv[2]) : 7;
    int profile, r;
    double t[64];
    if (repeats < 1 || repeats > 64) {
        repeats = 7;
    }
    for (profile = 0; profile <= 2; profile++) {
        for (r = 0; r < repeats; r++) {
            t[r] = run(profile, steps);
        }
        qsort(t, (size_t)repeats, sizeof t[0], cmp);
        printf("%s %.2f %.2f\n", names[profile], t[repeats / 2], t[0]);
    }
    return 0;
}
