/* Test harness for the exported C API (tests/test_export_api.py): calls every public function of
 * hsv_api.h on inputs read from stdin and prints the results, so that Python can compare them with
 * the CasADi Functions the library was generated from.
 *
 * Input, one call per line: a command word, then its arguments as decimal doubles.
 *   dynamics  x[7] u[3] p[5]                  -> hsv_plant_dynamics
 *   step      x[7] u[3] p[5]                  -> hsv_plant_step
 *   allocate  dM kappa qbar T                 -> hsv_allocate
 *   qp        dM kappa qbar T de_prev phi_prev dt -> hsv_allocate_qp
 *   init      x0[7] u0[3] kappa0 V0 gamma0    -> hsv_controller_init (the harness keeps one controller)
 *   ctrl      x[7] V_c gamma_c kappa_c        -> hsv_controller_step with aux, then the state
 *   ctrl_noaux x[7] V_c gamma_c kappa_c       -> hsv_controller_step with aux = NULL, then the state
 * Output, one line per call: the command word, the status, then every output value (%.17g reads back
 * exactly).  Exit 1 on malformed input. */
#include <stdio.h>
#include <string.h>
#include "hsv_api.h"

static int read_doubles(double *v, int n) {
    for (int i = 0; i < n; ++i)
        if (scanf("%lf", &v[i]) != 1) return 0;
    return 1;
}

static void print_values(const double *v, int n) {
    for (int i = 0; i < n; ++i) printf(" %.17g", v[i]);
}

int main(void) {
    char cmd[32];
    hsv_controller_t ctrl;
    memset(&ctrl, 0, sizeof ctrl);
    while (scanf("%31s", cmd) == 1) {
        double a[HSV_NX + HSV_NU + HSV_NP + 8];
        int status;
        if (strcmp(cmd, "dynamics") == 0 || strcmp(cmd, "step") == 0) {
            double out[HSV_NX];
            if (!read_doubles(a, HSV_NX + HSV_NU + HSV_NP)) return 1;
            status = cmd[0] == 'd' ? hsv_plant_dynamics(a, a + HSV_NX, a + HSV_NX + HSV_NU, out)
                                   : hsv_plant_step(a, a + HSV_NX, a + HSV_NX + HSV_NU, out);
            printf("%s %d", cmd, status);
            print_values(out, HSV_NX);
        } else if (strcmp(cmd, "allocate") == 0) {
            double out[6];
            if (!read_doubles(a, 4)) return 1;
            status = hsv_allocate(a[0], a[1], a[2], a[3], out);
            printf("%s %d", cmd, status);
            print_values(out, 6);
        } else if (strcmp(cmd, "qp") == 0) {
            double out[5];
            if (!read_doubles(a, 7)) return 1;
            status = hsv_allocate_qp(a[0], a[1], a[2], a[3], a[4], a[5], a[6], out);
            printf("%s %d", cmd, status);
            print_values(out, 5);
        } else if (strcmp(cmd, "init") == 0) {
            if (!read_doubles(a, HSV_NX + HSV_NU + 3)) return 1;
            status = hsv_controller_init(&ctrl, a, a + HSV_NX, a[HSV_NX + HSV_NU], a[HSV_NX + HSV_NU + 1],
                                         a[HSV_NX + HSV_NU + 2]);
            printf("%s %d", cmd, status);
            print_values(ctrl.c, HSV_NC);
        } else if (strcmp(cmd, "ctrl") == 0 || strcmp(cmd, "ctrl_noaux") == 0) {
            double u[HSV_NU], aux[HSV_NAUX];
            int with_aux = strcmp(cmd, "ctrl") == 0;
            if (!read_doubles(a, HSV_NX + 3)) return 1;
            status = hsv_controller_step(&ctrl, a, a[HSV_NX], a[HSV_NX + 1], a[HSV_NX + 2], u,
                                         with_aux ? aux : NULL);
            printf("%s %d", cmd, status);
            print_values(u, HSV_NU);
            if (with_aux) print_values(aux, HSV_NAUX);
            print_values(ctrl.c, HSV_NC);
        } else {
            fprintf(stderr, "unknown command %s\n", cmd);
            return 1;
        }
        printf("\n");
    }
    return 0;
}
