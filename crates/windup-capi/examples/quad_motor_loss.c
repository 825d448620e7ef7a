/* A quadrotor (X layout) loses motor 0: windup keeps roll, pitch and thrust where the
 * remaining three motors can, and reports what they cannot.
 *
 * Build (from the repository root, after `cargo build --release -p windup-capi`):
 *   gcc -std=c11 -Icrates/windup-capi/include crates/windup-capi/examples/quad_motor_loss.c \
 *       target/release/libwindup_c.a -lpthread -ldl -lm -o quad_motor_loss && ./quad_motor_loss
 *
 * Outputs: roll, pitch, yaw torque (N·m) and thrust (N). Actuators: motor thrusts (N), each in
 * [0, 8] N and slewing at most 0.8 N per 2.5 ms tick. */

#include <stdio.h>

#include "windup.h"

#define M 4
#define N 4

int main(void) {
    const double arm = 0.17, yaw_per_newton = 0.016;
    /* J row-major: rows roll, pitch, yaw, thrust; motors front-right, rear-left, front-left,
     * rear-right (PX4's quad X numbering). */
    const double j[M * N] = {
        -arm, arm,  arm,  -arm,             /* roll */
        arm,  -arm, arm,  -arm,             /* pitch */
        yaw_per_newton, yaw_per_newton, -yaw_per_newton, -yaw_per_newton, /* yaw */
        1.0,  1.0,  1.0,  1.0,              /* thrust */
    };
    const double q[M] = {100.0, 100.0, 1.0, 10.0}; /* roll/pitch matter most, yaw least */
    const double r[N] = {1e-3, 1e-3, 1e-3, 1e-3};
    double min[N] = {0, 0, 0, 0}, max[N] = {8, 8, 8, 8};
    const double slew[N] = {0.8, 0.8, 0.8, 0.8}, trim[N] = {3.5, 3.5, 3.5, 3.5};
    const double setpoint[M] = {0.0, 0.0, 0.0, 14.0}; /* hover at 1.43 kg */

    WindupAllocator *alloc = NULL;
    WindupCode code = windup_create(M, N, q, r, NULL, &alloc);
    if (code != WINDUP_CODE_OK) {
        fprintf(stderr, "windup_create: %s\n", windup_code_message(code));
        return 1;
    }
    printf("memory: %zu bytes at creation, iteration bound %u per tick\n", windup_memory_bytes(M, N),
           windup_iteration_bound(N));
    windup_set_effectiveness(alloc, j, WINDUP_LAYOUT_ROW_MAJOR);
    windup_set_slew_limits(alloc, slew);
    windup_set_trim(alloc, trim);

    double u[N], unmet[M];
    for (int tick = 0; tick < 12; tick++) {
        if (tick == 3) { /* motor 0 fails: pinned at zero thrust */
            min[0] = 0.0;
            max[0] = 0.0;
        }
        windup_set_actuator_limits(alloc, min, max);
        code = windup_allocate(alloc, setpoint, u);
        if (code != WINDUP_CODE_OK) {
            fprintf(stderr, "tick %d: %s\n", tick, windup_code_message(code));
            windup_destroy(alloc);
            return 1;
        }
        WindupReport rep;
        windup_report(alloc, &rep);
        windup_unmet(alloc, unmet);
        printf("tick %2d  u = [%5.2f %5.2f %5.2f %5.2f] N  unmet roll %+.3f pitch %+.3f yaw %+.3f N·m thrust %+.2f N"
               "  (%u held, %u iterations)\n",
               tick, u[0], u[1], u[2], u[3], unmet[0], unmet[1], unmet[2], unmet[3], rep.held, rep.iterations);
    }
    windup_destroy(alloc);
    return 0;
}
