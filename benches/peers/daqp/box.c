/*
 * windup's harness for DAQP (github:darnstrom/daqp), ordinary (single-level) QP mode, on the
 * box-constrained control-allocation problems that
 * `peer_compare issue-export` writes.
 *
 *   box time  PROBLEMS OUT.csv
 *   box count PROBLEMS FAMILY cold|cold-empty|hot|again REPS
 *
 * Problem (per problem in the file):
 *   minimise 1/2 |J u - v|^2_Q + 1/2 |u - p|^2_R   s.t. lower <= u <= upper
 * posed for DAQP as
 *   H = J' diag(Q) J + diag(R)   (dense, n x n, row-major, both triangles)
 *   f = -(J' diag(Q) v + diag(R) p)
 *   n simple bounds (ms = m = n), no general constraints (A = NULL).
 * H and f are formed again on every solve, from J, Q, R, v, p, and handed to
 * daqp_update_ldp(DAQP_UPDATE_Rinv | DAQP_UPDATE_v | DAQP_UPDATE_d).
 * (With Rinv in the mask DAQP always re-forms M, and with it calls
 * reset_daqp_workspace, so the LDL factor of the working set is dropped on
 * every solve; the sense flags survive.)
 *
 * Modes (one workspace, one setup_daqp, per family and mode):
 *   cold  : before each solve the ACTIVE/LOWER/IMMUTABLE flags of every
 *           constraint are cleared, so DAQP starts from the empty working set
 *           (DAQP re-marks equal-bound constraints itself in check_bounds;
 *           there are none in these families).
 *   hot   : the family's problems in order; each solve starts from the
 *           previous solve's final working set: sense flags are left as DAQP
 *           left them and, after daqp_update_ldp, daqp_activate_constraints
 *           re-adds every constraint still marked active (unless
 *           update_ldp already did so itself, i.e. n_active > 0).
 *   again : a problem is solved once cold, then solved again (same data,
 *           full update_ldp) starting from its own final working set, as hot.
 * Settings: daqp_default_settings.
 *
 * time: per problem and mode, median over 11 batches (each >= 20 us) of
 *   batch time / solves in batch, back-to-back solves of that problem
 *   (cold, again). hot: a batch is P whole passes over the family in order,
 *   value = median over 11 batches of batch time / (P * problems), written
 *   for every problem index of the family; the iterations and u of a hot row
 *   are those of that problem's solve in the last pass.
 *   index = position of the problem in PROBLEMS (0-based, over all
 *   families), as peer_compare writes it.
 *   DAQP's cold rows are written under mode "cold" and again under
 *   "cold-empty" (DAQP's cold start is the empty working set; the same
 *   numbers, measured once).
 * count (for callgrind, instructions/solve = (Ir(REPS) - Ir(0)) / (REPS*N)):
 *   cold / cold-empty : REPS passes over the family, every solve cold.
 *   hot   : REPS passes over the family (the first solve starts from the
 *           fresh workspace, i.e. empty working set).
 *   again : each problem is solved once cold (also at REPS = 0) and then
 *           REPS more times from its own final working set.
 */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include <time.h>

#include "api.h"
#include "utils.h"
#include "read.h"

/* ------------------------------------------------------------------ file */

typedef struct {
    int m, n;
    double *J, *Q, *R, *v, *p, *lo, *up;
} Prob;

typedef struct {
    char name[64];
    int m, n, count;
    int first; /* global index (position in the file) of its first problem */
    Prob *pr; /* pointers into the global array */
} Family;

static int read_families(const char *path, Family **out){
    load(path);

    expect("windup-problems"); geti(); int np = geti(); /* header: windup-problems 1 548 */
    Prob *all = calloc(np, sizeof(Prob));
    char (*names)[64] = calloc(np, 64);
    for(int k = 0; k < np; k++){
        Prob *p = &all[k];
        expect("problem");
        snprintf(names[k], 64, "%s", tok());
        p->m = geti(); p->n = geti();
        p->J = getvec("J", p->m * p->n);
        p->Q = getvec("Q", p->m);
        p->R = getvec("R", p->n);
        p->v = getvec("v", p->m);
        p->p = getvec("p", p->n);
        p->lo = getvec("lower", p->n);
        p->up = getvec("upper", p->n);
    }
    if(tok() != NULL){ fprintf(stderr, "parse error: trailing data\n"); exit(2); }
    /* group consecutive problems with the same family name */
    Family *fs = calloc(np, sizeof(Family));
    int nf = 0;
    for(int k = 0; k < np; k++){
        if(nf == 0 || strcmp(fs[nf-1].name, names[k])){
            for(int q = 0; q < nf; q++)
                if(!strcmp(fs[q].name, names[k])){ fprintf(stderr, "family %s not contiguous\n", names[k]); exit(2); }
            snprintf(fs[nf].name, 64, "%s", names[k]);
            fs[nf].m = all[k].m; fs[nf].n = all[k].n; fs[nf].pr = &all[k]; fs[nf].count = 0; fs[nf].first = k;
            nf++;
        }
        Family *F = &fs[nf-1];
        if(all[k].m != F->m || all[k].n != F->n){ fprintf(stderr, "family %s: mixed sizes\n", F->name); exit(2); }
        F->count++;
    }
    *out = fs;
    return nf;
}

/* ----------------------------------------------------------------- bench */

typedef struct {
    const Family *F;
    int n, m;
    double *H, *f, *W;
    int *sense0;
    DAQPProblem qp;
    DAQPWorkspace work;
    DAQPSettings settings;
    DAQPResult res;
    double *x;
    long bad_exit; /* solves with exitflag != DAQP_EXIT_OPTIMAL */
    int last_exit;
} Bench;

/* GCC vector extension (plain C, no intrinsics) for the 4-column blocks */
typedef double v4d __attribute__((vector_size(32)));

/* H = J' Q J + R, f = -(J' Q v + R p); J row-major m x n.
   W = diag(Q) J; the upper triangle of H is accumulated in blocks of four
   columns (kept in registers over k), then mirrored, so H is exactly
   symmetric. */
static void form(Bench *b, const Prob *p){
    const int m = p->m, n = p->n;
    double *restrict H = b->H, *restrict f = b->f, *restrict W = b->W;
    const double *restrict J = p->J;
    int i, j, k;
    for(k = 0; k < m; k++){
        const double qk = p->Q[k];
        for(j = 0; j < n; j++) W[(size_t)k * n + j] = qk * J[(size_t)k * n + j];
    }
    for(i = 0; i < n; i++){
        double *restrict Hi = H + (size_t)i * n;
        for(j = i; j + 4 <= n; j += 4){
            v4d acc = {0.0, 0.0, 0.0, 0.0}, jk;
            for(k = 0; k < m; k++){
                memcpy(&jk, J + (size_t)k * n + j, sizeof jk);
                acc += W[(size_t)k * n + i] * jk;
            }
            memcpy(Hi + j, &acc, sizeof acc);
        }
        for(; j < n; j++){
            double acc = 0.0;
            for(k = 0; k < m; k++) acc += W[(size_t)k * n + i] * J[(size_t)k * n + j];
            Hi[j] = acc;
        }
        double fi = 0.0;
        for(k = 0; k < m; k++) fi += W[(size_t)k * n + i] * p->v[k];
        f[i] = -(fi + p->R[i] * p->p[i]);
        Hi[i] += p->R[i];
    }
    for(i = 0; i < n; i++)
        for(j = i + 1; j < n; j++) H[(size_t)j * n + i] = H[(size_t)i * n + j];
}

static void bench_setup(Bench *b, const Family *F){
    memset(b, 0, sizeof *b);
    b->F = F;
    b->n = F->n; b->m = F->m;
    const int n = b->n;
    b->H = malloc(sizeof(double) * n * n);
    b->f = malloc(sizeof(double) * n);
    b->W = malloc(sizeof(double) * n * F->m);
    b->sense0 = calloc(n, sizeof(int));
    b->x = malloc(sizeof(double) * n);
    form(b, &F->pr[0]);
    DAQPProblem *qp = &b->qp;
    qp->n = n; qp->m = n; qp->ms = n;
    qp->H = b->H; qp->f = b->f; qp->A = NULL;
    qp->bupper = F->pr[0].up; qp->blower = F->pr[0].lo;
    qp->sense = b->sense0; /* all zero at setup: empty working set */
    qp->break_points = NULL; qp->nh = 1;
    qp->problem_type = 0;
    daqp_default_settings(&b->settings);
    b->work.settings = &b->settings;
    int flag = setup_daqp(qp, &b->work, NULL);
    if(flag < 0){ fprintf(stderr, "setup_daqp failed: %d\n", flag); exit(3); }
    b->res.x = b->x;
    b->res.lam = NULL;
}

static const int UPDATE_MASK = DAQP_UPDATE_Rinv | DAQP_UPDATE_v | DAQP_UPDATE_d;

/* One solve of problem p. warm = 0: from the empty working set;
   warm = 1: from the working set the previous solve in this workspace ended with. */
static inline void bench_solve(Bench *b, const Prob *p, int warm){
    DAQPWorkspace *w = &b->work;
    int i;
    form(b, p);
    b->qp.bupper = p->up; b->qp.blower = p->lo;
    if(!warm)
        for(i = 0; i < b->n; i++) w->sense[i] &= ~(DAQP_ACTIVE | DAQP_LOWER | DAQP_IMMUTABLE);
    int e = daqp_update_ldp(UPDATE_MASK, w, &b->qp);
    if(e < 0){ b->last_exit = 100 - e; b->bad_exit++; return; }
    if(warm && w->n_active == 0){
        e = daqp_activate_constraints(w);
        if(e < 0){ b->last_exit = 200 - e; b->bad_exit++; return; }
    }
    daqp_solve(&b->res, w);
    b->last_exit = b->res.exitflag;
    if(b->res.exitflag != DAQP_EXIT_OPTIMAL) b->bad_exit++;
}

/* ------------------------------------------------------------------ time */

static double now_ns(void){
    struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e9 + ts.tv_nsec;
}
static int cmpd(const void *a, const void *b){
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

#define NBATCH 11
#define MIN_BATCH_NS 20e3
#define WARM_NS 100e3

enum { MODE_COLD, MODE_HOT, MODE_AGAIN };

/* solves of one problem; cold: every solve cold; again: every solve warm
   (the caller has solved it once cold before). */
static long run_one(Bench *b, const Prob *p, int warm, long K){
    for(long i = 0; i < K; i++) bench_solve(b, p, warm);
    return K;
}
static void run_passes(Bench *b, long P){
    const Family *F = b->F;
    for(long r = 0; r < P; r++)
        for(int k = 0; k < F->count; k++) bench_solve(b, &F->pr[k], 1);
}

/* median ns per solve of problem p (cold or again) */
static double time_one(Bench *b, const Prob *p, int warm){
    double t0 = now_ns();
    while(now_ns() - t0 < WARM_NS) run_one(b, p, warm, 8);
    long K = 1;
    for(;;){
        double a = now_ns(); run_one(b, p, warm, K);
        if(now_ns() - a >= MIN_BATCH_NS) break;
        K *= 2;
    }
    double med[NBATCH];
    for(int r = 0; r < NBATCH; r++){
        long KK = K; double a, d;
        for(;;){
            a = now_ns(); run_one(b, p, warm, KK); d = now_ns() - a;
            if(d >= MIN_BATCH_NS) break;
            KK *= 2;
        }
        med[r] = d / KK;
    }
    qsort(med, NBATCH, sizeof(double), cmpd);
    return med[NBATCH / 2];
}

static double time_hot(Bench *b){
    const long N = b->F->count;
    double t0 = now_ns();
    while(now_ns() - t0 < 10 * WARM_NS) run_passes(b, 1);
    long P = 1;
    for(;;){
        double a = now_ns(); run_passes(b, P);
        if(now_ns() - a >= MIN_BATCH_NS) break;
        P *= 2;
    }
    double med[NBATCH];
    for(int r = 0; r < NBATCH; r++){
        long PP = P; double a, d;
        for(;;){
            a = now_ns(); run_passes(b, PP); d = now_ns() - a;
            if(d >= MIN_BATCH_NS) break;
            PP *= 2;
        }
        med[r] = d / (PP * N);
    }
    qsort(med, NBATCH, sizeof(double), cmpd);
    return med[NBATCH / 2];
}

/* u the way peer_compare writes it: %.17e with a Rust-style exponent
   (no '+', no leading zeros), space separated */
static void put_num(FILE *fp, double x){
    char s[64];
    snprintf(s, sizeof s, "%.17e", x);
    char *e = strchr(s, 'e');
    if(!e){ fputs(s, fp); return; } /* inf / nan */
    *e = 0;
    int ex = atoi(e + 1);
    fprintf(fp, "%se%d", s, ex);
}
static void put_row(FILE *fp, const char *fam, const char *mode, int idx, int iter,
                    double ns, const double *u, int n){
    fprintf(fp, "%s,%s,%d,%d,%.1f,", fam, mode, idx, iter, ns);
    for(int j = 0; j < n; j++){ if(j) fputc(' ', fp); put_num(fp, u[j]); }
    fputc('\n', fp);
}

static int cmd_time(Family *fs, int nf, const char *out){
    FILE *fp = fopen(out, "w");
    if(!fp){ perror(out); return 2; }
    fprintf(fp, "family,mode,index,iterations,ns,u\n");
    /* spin the core up */
    {
        Bench b; bench_setup(&b, &fs[0]);
        double t0 = now_ns();
        while(now_ns() - t0 < 300e6) run_passes(&b, 1);
    }
    long bad = 0;
    for(int q = 0; q < nf; q++){
        const Family *F = &fs[q];
        const int n = F->n, N = F->count;
        double *U = malloc(sizeof(double) * n * N);
        int *it = malloc(sizeof(int) * N);
        double *ns = malloc(sizeof(double) * N);
        Bench b;

        /* cold */
        bench_setup(&b, F);
        for(int k = 0; k < N; k++){
            ns[k] = time_one(&b, &F->pr[k], 0);
            bench_solve(&b, &F->pr[k], 0); /* result of a cold solve */
            it[k] = b.res.iter; memcpy(U + (size_t)k * n, b.x, sizeof(double) * n);
        }
        bad += b.bad_exit;
        for(int k = 0; k < N; k++) put_row(fp, F->name, "cold", F->first + k, it[k], ns[k], U + (size_t)k * n, n);
        for(int k = 0; k < N; k++) put_row(fp, F->name, "cold-empty", F->first + k, it[k], ns[k], U + (size_t)k * n, n);

        /* hot */
        bench_setup(&b, F);
        double hns = time_hot(&b);
        for(int k = 0; k < N; k++){ /* one more pass, recorded */
            bench_solve(&b, &F->pr[k], 1);
            it[k] = b.res.iter; memcpy(U + (size_t)k * n, b.x, sizeof(double) * n);
        }
        bad += b.bad_exit;
        for(int k = 0; k < N; k++) put_row(fp, F->name, "hot", F->first + k, it[k], hns, U + (size_t)k * n, n);

        /* again */
        bench_setup(&b, F);
        for(int k = 0; k < N; k++){
            bench_solve(&b, &F->pr[k], 0); /* first solve of this problem */
            ns[k] = time_one(&b, &F->pr[k], 1);
            bench_solve(&b, &F->pr[k], 1);
            it[k] = b.res.iter; memcpy(U + (size_t)k * n, b.x, sizeof(double) * n);
        }
        bad += b.bad_exit;
        for(int k = 0; k < N; k++) put_row(fp, F->name, "again", F->first + k, it[k], ns[k], U + (size_t)k * n, n);
        free(U); free(it); free(ns);
    }
    fclose(fp);
    fprintf(stderr, "wrote %s (%ld solves with exitflag != 1)\n", out, bad);
    return bad ? 1 : 0;
}

/* ----------------------------------------------------------------- count */

static int cmd_count(Family *fs, int nf, const char *fam, const char *mode, long reps){
    const Family *F = NULL;
    for(int q = 0; q < nf; q++) if(!strcmp(fs[q].name, fam)) F = &fs[q];
    if(!F){ fprintf(stderr, "no family %s\n", fam); return 2; }
    int md;
    if(!strcmp(mode, "cold") || !strcmp(mode, "cold-empty")) md = MODE_COLD;
    else if(!strcmp(mode, "hot")) md = MODE_HOT;
    else if(!strcmp(mode, "again")) md = MODE_AGAIN;
    else { fprintf(stderr, "bad MODE %s\n", mode); return 2; }
    static Bench b;
    bench_setup(&b, F);
    const int N = F->count;
    long iters = 0, solves = 0;
    if(md == MODE_AGAIN){
        for(int k = 0; k < N; k++){
            bench_solve(&b, &F->pr[k], 0);
            for(long r = 0; r < reps; r++){
                bench_solve(&b, &F->pr[k], 1);
                iters += b.res.iter; solves++;
            }
        }
    } else {
        for(long r = 0; r < reps; r++)
            for(int k = 0; k < N; k++){
                bench_solve(&b, &F->pr[k], md == MODE_HOT);
                iters += b.res.iter; solves++;
            }
    }
    printf("%s %s: %d problems, %ld reps, %.3f iterations per solve, %ld bad exits\n",
           F->name, mode, N, reps, solves ? (double)iters / solves : 0.0, b.bad_exit);
    return b.bad_exit ? 1 : 0;
}

/* ------------------------------------------------------------------ main */

int main(int argc, char **argv){
    if(argc == 4 && !strcmp(argv[1], "time")){
        Family *fs; int nf = read_families(argv[2], &fs);
        return cmd_time(fs, nf, argv[3]);
    }
    if(argc == 6 && !strcmp(argv[1], "count")){
        Family *fs; int nf = read_families(argv[2], &fs);
        return cmd_count(fs, nf, argv[3], argv[4], atol(argv[5]));
    }
    fprintf(stderr, "usage: %s time PROBLEMS OUT.csv\n"
                    "       %s count PROBLEMS FAMILY cold|cold-empty|hot|again REPS\n", argv[0], argv[0]);
    return 2;
}
