/* A quadrotor (X layout) loses motor 0. With one weighted criterion windup spreads the
 * shortfall over every axis (roll and pitch errors that would flip a real vehicle); with
 * priority levels [roll, pitch] > [thrust] > [yaw] it holds roll and pitch exactly, thrust as
 * far as the box allows, and gives up yaw, reporting which level the box limited.
 *
 * Build (from the repository root, after `cargo build --release -p windup-capi`):
 *   gcc -std=c11 -Icrates/windup-capi/include crates/windup-capi/examples/quad_motor_loss.c \
 *       target/release/libwindup_c.a -lm -o quad_motor_loss && ./quad_motor_loss
 *
 * Outputs: roll, pitch, yaw torque (N·m) and thrust (N). Actuators: motor thrusts (N), each in
 * [0, 8] N and slewing at most 0.8 N per 2.5 ms tick. */

#include <stdio.h>

#include "windup.h"

#define M 4
#define N 4

/* Twelve ticks, motor 0 failing at tick 3; `levels` null for one weighted criterion. */
static int fly(const char *name, const uint32_t *levels) {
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
    const double setpoint[M] = {0.05, 0.0, 0.02, 14.0}; /* hover at 1.43 kg, a small roll and yaw */

    WindupAllocator *alloc = NULL;
    WindupCode code = windup_create(M, N, q, r, NULL, &alloc);
    if (code == WINDUP_CODE_OK && levels) code = windup_set_priorities(alloc, levels, NULL);
    if (code != WINDUP_CODE_OK) {
        fprintf(stderr, "%s: %s\n", name, windup_code_message(code));
        windup_destroy(alloc);
        return 1;
    }
    printf("%s: at most %zu heap bytes, all at setup\n", name,
           windup_memory_bytes(M, N) + (levels ? windup_priority_memory_bytes(M, N, 3, 0) : 0));
    windup_set_effectiveness(alloc, j, WINDUP_LAYOUT_ROW_MAJOR);
    windup_set_slew_limits(alloc, slew);
    windup_set_trim(alloc, trim);

    double u[N], unmet[M];
    WindupReport rep;
    for (int tick = 0; tick < 12; tick++) {
        if (tick == 3) { /* motor 0 fails: pinned at zero thrust */
            min[0] = 0.0;
            max[0] = 0.0;
        }
        windup_set_actuator_limits(alloc, min, max);
        code = windup_allocate(alloc, setpoint, u);
        if (code != WINDUP_CODE_OK) {
            fprintf(stderr, "%s, tick %d: %s\n", name, tick, windup_code_message(code));
            windup_destroy(alloc);
            return 1;
        }
        windup_report(alloc, &rep);
        windup_unmet(alloc, unmet);
        printf("tick %2d  u = [%5.2f %5.2f %5.2f %5.2f] N  unmet roll %+.1e pitch %+.1e yaw %+.1e N·m thrust %+.2f N"
               "  (%u held, %u iterations)\n",
               tick, u[0], u[1], u[2], u[3], unmet[0], unmet[1], unmet[2], unmet[3], rep.held, rep.iterations);
    }
    printf("iteration bound per tick: %u\n", rep.iteration_bound);
    if (levels) {
        int32_t first;
        windup_first_limited_level(alloc, &first);
        printf("first level the box limited: %d (0: roll and pitch, 1: thrust, 2: yaw)\n", (int)first);
    }
    windup_destroy(alloc);
    return 0;
}

int main(void) {
    /* Each output's level: roll and pitch 0, yaw 2, thrust 1. */
    const uint32_t px4_order[M] = {0, 0, 2, 1};
    return fly("one weighted criterion", NULL) || fly("priorities [roll, pitch] > [thrust] > [yaw]", px4_order);
}
