/* The horizon QPs of `horizon_cold export` solved by HPIPM's OCP QP interior point method,
 * for scripts/peer-hpipm. Written for windup; HPIPM and BLASFEO are built outside the
 * repository from their own sources.
 *
 * The QP: min Σ_t ½ u_tᵀ H_t u_t + g_tᵀ u_t over u_0..u_{H−1}, lo ≤ u_t ≤ hi, |u_t − u_{t−1}| ≤ ρ.
 * As an OCP: the state x_k = u_k (n), the input v_k = u_{k+1} − u_k (n, stages 0..H−2), the
 * dynamics x_{k+1} = x_k + v_k; state cost (H_k, g_k), no input cost; the box on the states, ±ρ
 * on the inputs.
 *
 *   ocp FILE MODE START REPS
 *
 * MODE: speed_abs | speed | balance | robust (HPIPM's presets); START: cold (HPIPM's own initial point) or
 * shifted (the QPs are one receding move: each starts from the previous answer one stage on,
 * HPIPM's primal warm start); REPS passes over the QPs.
 *
 * Prints one line: QPs, median / worst iterations, median time per QP (µs; setting the data and
 * solving), the largest relative cost difference from the file's (ours), the failures. With
 * REPS = 0 it reads and sets up only (the instruction count's baseline). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "hpipm_d_ocp_qp.h"
#include "hpipm_d_ocp_qp_dim.h"
#include "hpipm_d_ocp_qp_ipm.h"
#include "hpipm_d_ocp_qp_sol.h"

static int cmp_int(const void *a, const void *b) { return *(const int *)a - *(const int *)b; }
static int cmp_dbl(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double read_num(FILE *f) {
    double v;
    if (fscanf(f, "%lf", &v) != 1) {
        fprintf(stderr, "ocp: malformed problem file\n");
        exit(2);
    }
    return v;
}

int main(int argc, char **argv) {
    if (argc != 5) {
        fprintf(stderr, "usage: ocp FILE speed_abs|speed|balance|robust cold|shifted REPS\n");
        return 2;
    }
    FILE *f = fopen(argv[1], "r");
    if (!f) {
        perror(argv[1]);
        return 2;
    }
    enum hpipm_mode mode = !strcmp(argv[2], "speed_abs") ? SPEED_ABS
                           : !strcmp(argv[2], "speed")   ? SPEED
                           : !strcmp(argv[2], "balance") ? BALANCE
                                                         : ROBUST;
    int shifted = !strcmp(argv[3], "shifted");
    int reps = atoi(argv[4]);
    int n = (int)read_num(f), h = (int)read_num(f), count = (int)read_num(f);
    double rho = read_num(f);
    int N = h - 1;
    /* Per QP: per tick lo, hi (n each), H (n·n), g (n); then the cost. */
    int per_tick = 2 * n + n * n + n;
    double *data = malloc(sizeof(double) * (size_t)count * (size_t)(h * per_tick + 1));
    for (int q = 0; q < count; q++) {
        for (int k = 0; k < h * per_tick + 1; k++) data[(size_t)q * (h * per_tick + 1) + k] = read_num(f);
    }
    fclose(f);

    int *nx = calloc(h, sizeof(int)), *nu = calloc(h, sizeof(int)), *nbx = calloc(h, sizeof(int));
    int *nbu = calloc(h, sizeof(int)), *ng = calloc(h, sizeof(int)), *ns = calloc(h, sizeof(int));
    for (int k = 0; k <= N; k++) {
        nx[k] = n;
        nbx[k] = n;
        nu[k] = k < N ? n : 0;
        nbu[k] = nu[k];
    }
    void *dim_mem = malloc(d_ocp_qp_dim_memsize(N));
    struct d_ocp_qp_dim dim;
    d_ocp_qp_dim_create(N, &dim, dim_mem);
    d_ocp_qp_dim_set_all(nx, nu, nbx, nbu, ng, ns, &dim);

    void *qp_mem = malloc(d_ocp_qp_memsize(&dim));
    struct d_ocp_qp qp;
    d_ocp_qp_create(&dim, &qp, qp_mem);
    void *sol_mem = malloc(d_ocp_qp_sol_memsize(&dim));
    struct d_ocp_qp_sol sol;
    d_ocp_qp_sol_create(&dim, &sol, sol_mem);
    void *arg_mem = malloc(d_ocp_qp_ipm_arg_memsize(&dim));
    struct d_ocp_qp_ipm_arg arg;
    d_ocp_qp_ipm_arg_create(&dim, &arg, arg_mem);
    d_ocp_qp_ipm_arg_set_default(mode, &arg);
    double tol = 1e-10;
    int iter_max = 100;
    d_ocp_qp_ipm_arg_set_tol_stat(&tol, &arg);
    d_ocp_qp_ipm_arg_set_tol_eq(&tol, &arg);
    d_ocp_qp_ipm_arg_set_tol_ineq(&tol, &arg);
    d_ocp_qp_ipm_arg_set_tol_comp(&tol, &arg);
    d_ocp_qp_ipm_arg_set_iter_max(&iter_max, &arg);
    int warm_start = shifted;
    d_ocp_qp_ipm_arg_set_warm_start(&warm_start, &arg);
    void *ws_mem = malloc(d_ocp_qp_ipm_ws_memsize(&dim, &arg));
    struct d_ocp_qp_ipm_ws ws;
    d_ocp_qp_ipm_ws_create(&dim, &arg, &ws, ws_mem);

    /* Column-major blocks for d_ocp_qp_set_all. */
    double *eye = calloc((size_t)n * n, sizeof(double)), *zero = calloc((size_t)n * n, sizeof(double));
    double *zvec = calloc(n, sizeof(double)), *rlo = malloc(sizeof(double) * n), *rhi = malloc(sizeof(double) * n);
    int *idx = malloc(sizeof(int) * n);
    for (int i = 0; i < n; i++) {
        eye[i * n + i] = 1.0;
        rlo[i] = -rho;
        rhi[i] = rho;
        idx[i] = i;
    }
    double **hA = malloc(sizeof(double *) * h), **hB = malloc(sizeof(double *) * h), **hb = malloc(sizeof(double *) * h);
    double **hQ = malloc(sizeof(double *) * h), **hS = malloc(sizeof(double *) * h), **hR = malloc(sizeof(double *) * h);
    double **hq = malloc(sizeof(double *) * h), **hr = malloc(sizeof(double *) * h);
    double **hlbx = malloc(sizeof(double *) * h), **hubx = malloc(sizeof(double *) * h);
    double **hlbu = malloc(sizeof(double *) * h), **hubu = malloc(sizeof(double *) * h);
    int **hidxbx = malloc(sizeof(int *) * h), **hidxbu = malloc(sizeof(int *) * h);
    double **none = calloc(h, sizeof(double *));
    double *qcol = malloc(sizeof(double) * (size_t)h * n * n);
    for (int k = 0; k <= N; k++) {
        hA[k] = eye;
        hB[k] = eye;
        hb[k] = zvec;
        hS[k] = zero;
        hR[k] = zero;
        hr[k] = zvec;
        hlbu[k] = rlo;
        hubu[k] = rhi;
        hidxbx[k] = idx;
        hidxbu[k] = idx;
        hQ[k] = qcol + (size_t)k * n * n;
    }

    double *x = malloc(sizeof(double) * n);
    double *prev_x = calloc((size_t)h * n, sizeof(double)), *prev_u = calloc((size_t)h * n, sizeof(double));
    int *iters = malloc(sizeof(int) * (count > 0 ? count : 1));
    double *times = malloc(sizeof(double) * (count > 0 ? count : 1));
    double worst_rel = 0.0;
    int failures = 0;
    for (int rep = 0; rep < reps; rep++) {
        for (int q = 0; q < count; q++) {
            const double *p = data + (size_t)q * (h * per_tick + 1);
            struct timespec a, b;
            clock_gettime(CLOCK_MONOTONIC, &a);
            for (int k = 0; k <= N; k++) {
                const double *tick = p + (size_t)k * per_tick;
                hlbx[k] = (double *)tick;
                hubx[k] = (double *)tick + n;
                /* H_t is symmetric: row-major reads as column-major. */
                memcpy(hQ[k], tick + 2 * n, sizeof(double) * n * n);
                hq[k] = (double *)tick + 2 * n + n * n;
            }
            d_ocp_qp_set_all(hA, hB, hb, hQ, hS, hR, hq, hr, hidxbx, hlbx, hubx, hidxbu, hlbu, hubu, none, none, none,
                             none, none, none, none, none, NULL, NULL, none, none, &qp);
            if (shifted && q > 0) {
                /* The previous answer one stage on; the last stage kept, its input zero. */
                for (int k = 0; k <= N; k++) {
                    int from = k < N ? k + 1 : N;
                    d_ocp_qp_sol_set_x(k, prev_x + (size_t)from * n, &sol);
                    if (k < N) d_ocp_qp_sol_set_u(k, k + 1 < N ? prev_u + (size_t)(k + 1) * n : zvec, &sol);
                }
            }
            d_ocp_qp_ipm_solve(&qp, &sol, &arg, &ws);
            clock_gettime(CLOCK_MONOTONIC, &b);
            if (shifted) {
                for (int k = 0; k <= N; k++) {
                    d_ocp_qp_sol_get_x(k, &sol, prev_x + (size_t)k * n);
                    if (k < N) d_ocp_qp_sol_get_u(k, &sol, prev_u + (size_t)k * n);
                }
            }
            int status, it;
            d_ocp_qp_ipm_get_status(&ws, &status);
            d_ocp_qp_ipm_get_iter(&ws, &it);
            if (rep == reps - 1) {
                iters[q] = it;
                times[q] = (b.tv_sec - a.tv_sec) * 1e6 + (b.tv_nsec - a.tv_nsec) * 1e-3;
                failures += status != 0;
                /* The cost at HPIPM's answer, against ours. */
                double cost = 0.0;
                for (int k = 0; k <= N; k++) {
                    const double *tick = p + (size_t)k * per_tick;
                    d_ocp_qp_sol_get_x(k, &sol, x);
                    for (int i = 0; i < n; i++) {
                        double hx = 0.0;
                        for (int j = 0; j < n; j++) hx += tick[2 * n + i * n + j] * x[j];
                        cost += 0.5 * x[i] * hx + tick[2 * n + n * n + i] * x[i];
                    }
                }
                double ours = p[h * per_tick];
                double rel = fabs(cost - ours) / fmax(1.0, fabs(ours));
                if (rel > worst_rel) worst_rel = rel;
            }
        }
    }
    if (reps > 0) {
        qsort(iters, count, sizeof(int), cmp_int);
        qsort(times, count, sizeof(double), cmp_dbl);
        printf("H %d: %d QPs, HPIPM %s %s, iterations median %d worst %d, time median %.1f us, cost vs ours %.1e, "
               "status not success %d\n",
               h, count, argv[2], argv[3], iters[count / 2], iters[count - 1], times[count / 2], worst_rel, failures);
    }
    return 0;
}
