/* A controller cycle calling the zero-time-delay core with an external planner.
 *
 * Build and run (prints "k tau s s_dot s_ddot done" per cycle):
 *   cc -std=c99 -O2 -Izts_fmu/c examples/ztd_controller.c zts_fmu/c/ztd_core.c -lm -o ztd_ctl
 *   ./ztd_ctl 1100
 * The planner here is a quintic rest-to-rest move of T = 1 s; a real controller would
 * evaluate its own segment planner at the time the shaper asks for.
 */
#include <stdio.h>
#include <stdlib.h>

#include "ztd_core.h"

static ztd_core shaper; /* one fixed-size struct: no heap */

static void planner_eval(double tau, double T, double *s, double *ds_dtau)
{
    const double u = tau / T;
    if (u <= 0.0 || u >= 1.0) {
        *s = u <= 0.0 ? 0.0 : 1.0;
        *ds_dtau = 0.0;
        return;
    }
    *s = u * u * u * (10.0 + u * (-15.0 + 6.0 * u));
    *ds_dtau = u * u * (30.0 + u * (-60.0 + 30.0 * u)) / T;
}

int main(int argc, char **argv)
{
    ztd_params p;
    char msg[ZTD_MESSAGE_SIZE];
    int k, cycles = argc > 1 ? atoi(argv[1]) : 1100;
    ztd_default_params(&p); /* the paper's SI shaper, h = 1 ms, T = 1 s, t_acc = 0.2 s */
    p.profile = ZTD_PROFILE_EXTERNAL;
    if (ztd_init(&shaper, &p, msg, sizeof msg) != ZTD_OK) {
        fprintf(stderr, "shaper: %s\n", msg);
        return 2;
    }
    ztd_start(&shaper);
    for (k = 0; k < cycles; k++) {
        double s, ds_dtau;
        const double tau = shaper.out.tau_request;
        planner_eval(tau, p.move_duration, &s, &ds_dtau);
        ztd_step(&shaper, s, ds_dtau);
        printf("%d %.17g %.17g %.17g %.17g %d\n", k, tau, shaper.out.s, shaper.out.s_dot,
               shaper.out.s_ddot, shaper.out.done);
    }
    return 0;
}
