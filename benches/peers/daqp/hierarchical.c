/*
 * windup's harness for DAQP (github:darnstrom/daqp), hierarchical (lexicographic) mode, on the
 * prioritised control-allocation problems `prioritized_instructions export` writes.
 *
 *   hierarchical PROBLEMS CASE MODE START NTICKS
 *   hierarchical PROBLEMS CASE MODE START time
 *
 * MODE  : again | drift
 * START : cold | warm (the box's active flags of the previous solve kept)
 *
 * Posing (per tick), variables x = (u[0..n), alpha[0..nsc)):
 *   simple bounds  lower <= u <= upper,  0 <= alpha <= 1         (hard)
 *   per priority level, in order:
 *     unscaled: rows sqrt(Q_i) J_i,  lo = up = sqrt(Q_i) v_i      (Q_i = 0 rows dropped)
 *     scaled  : rows sqrt(Q_i) [J_i, -v_i e_alpha], lo = up = 0,
 *               then its own level with the single row alpha, lo = up = 1
 *   H = diag(R, 1e-3 per alpha), f = 0.
 *   Rows go in with equal bounds and sense = 0 (no soft flag): DAQP marks them
 *   as equalities and softens them level by level.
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

typedef struct { int scaled, count; int *rows; } Level;
typedef struct { double *J, *v, *u; } Tick;
typedef struct {
    char name[64];
    int m, n, nticks, nlev;
    Level *lev;
    double *Q, *R, *lo, *up;
    Tick *tk; /* 1 + nticks: [0] = again tick, [1..] = drift ticks */
} Case;

static int read_cases(const char *path, Case **out){
    load(path);

    tok(); geti(); int ncases = geti(); /* header: windup-prioritized 1 3 */
    Case *cs = calloc(ncases, sizeof(Case));
    for(int c = 0; c < ncases; c++){
        Case *k = &cs[c];
        expect("case");
        snprintf(k->name, sizeof k->name, "%s", tok());
        k->m = geti(); k->n = geti(); k->nticks = geti(); k->nlev = geti();
        k->lev = calloc(k->nlev, sizeof(Level));
        for(int l = 0; l < k->nlev; l++){
            expect("level");
            k->lev[l].scaled = geti();
            k->lev[l].count = geti();
            k->lev[l].rows = malloc(sizeof(int) * k->lev[l].count);
            for(int r = 0; r < k->lev[l].count; r++) k->lev[l].rows[r] = geti();
        }
        k->Q = getvec("Q", k->m);
        k->R = getvec("R", k->n);
        k->lo = getvec("lower", k->n);
        k->up = getvec("upper", k->n);
        k->tk = calloc(1 + k->nticks, sizeof(Tick));
        for(int t = 0; t <= k->nticks; t++){
            expect("tick");
            k->tk[t].J = getvec("J", k->m * k->n);
            k->tk[t].v = getvec("v", k->m);
            k->tk[t].u = getvec("u", k->n);
        }
    }
    *out = cs;
    return ncases;
}

/* --------------------------------------------------------------- problem */

enum { START_COLD, START_WARM };

typedef struct {
    const Case *k;
    int n, nsc, nv, ms, mA, m, nh;
    /* DAQP-level description: for each output row placed in A, which output
       row and which alpha (or -1); alpha rows have out = -1. */
    int *row_out, *row_alpha, *row_scaled;
    double *sqQ;
    int *bp;
    /* DAQP problem data (re-formed every solve) */
    double *H, *f, *A, *bu, *bl;
    int *sense;
    DAQPProblem qp;
    DAQPWorkspace work;
    DAQPSettings settings;
    double *x;
    DAQPResult res;
    int start;
} Bench;

static void bench_layout(Bench *b, const Case *k){
    memset(b, 0, sizeof *b);
    b->k = k;
    b->n = k->n;
    for(int l = 0; l < k->nlev; l++) b->nsc += k->lev[l].scaled ? 1 : 0;
    b->nv = b->n + b->nsc;
    b->ms = b->nv;
    b->sqQ = malloc(sizeof(double) * k->m);
    for(int i = 0; i < k->m; i++) b->sqQ[i] = sqrt(k->Q[i]);

    int maxrows = k->m + b->nsc;
    b->row_out = malloc(sizeof(int) * maxrows);
    b->row_alpha = malloc(sizeof(int) * maxrows);
    b->row_scaled = malloc(sizeof(int) * maxrows);
    b->bp = malloc(sizeof(int) * (k->nlev + b->nsc + 1));

    int nrow = 0, nlevel = 0, ia = 0;
    b->bp[nlevel++] = b->ms; /* hard part: simple bounds */
    for(int l = 0; l < k->nlev; l++){
        const Level *L = &k->lev[l];
        int start = nrow;
        for(int r = 0; r < L->count; r++){
            int o = L->rows[r];
            if(k->Q[o] == 0.0) continue;
            b->row_out[nrow] = o;
            b->row_alpha[nrow] = L->scaled ? ia : -1;
            b->row_scaled[nrow] = L->scaled;
            nrow++;
        }
        if(nrow > start) b->bp[nlevel++] = b->ms + nrow;
        if(L->scaled){
            b->row_out[nrow] = -1;
            b->row_alpha[nrow] = ia;
            b->row_scaled[nrow] = 1;
            nrow++;
            b->bp[nlevel++] = b->ms + nrow;
            ia++;
        }
    }
    b->mA = nrow;
    b->m = b->ms + nrow;
    b->nh = nlevel;

    b->H = malloc(sizeof(double) * b->nv * b->nv);
    b->f = malloc(sizeof(double) * b->nv);
    b->A = malloc(sizeof(double) * (b->mA > 0 ? b->mA : 1) * b->nv);
    b->bu = malloc(sizeof(double) * b->m);
    b->bl = malloc(sizeof(double) * b->m);
    b->sense = calloc(b->m, sizeof(int));
    b->x = malloc(sizeof(double) * b->nv);
}

/* Form H, f, A, bounds (and sense) for one tick, as a user handed J, v would. */
static void bench_form(Bench *b, const Tick *t, int first){
    const Case *k = b->k;
    const int n = b->n, nv = b->nv;
    int i, j;
    for(i = 0; i < nv * nv; i++) b->H[i] = 0.0;
    for(i = 0; i < n; i++) b->H[i * nv + i] = k->R[i];
    for(; i < nv; i++) b->H[i * nv + i] = 1e-3;
    for(i = 0; i < nv; i++) b->f[i] = 0.0;

    for(i = 0; i < n; i++){ b->bl[i] = k->lo[i]; b->bu[i] = k->up[i]; }
    for(; i < nv; i++){ b->bl[i] = 0.0; b->bu[i] = 1.0; }

    for(int r = 0; r < b->mA; r++){
        double *a = b->A + (size_t)r * nv;
        int o = b->row_out[r];
        for(j = 0; j < nv; j++) a[j] = 0.0;
        if(o < 0){ /* alpha = 1 level */
            a[n + b->row_alpha[r]] = 1.0;
            b->bl[b->ms + r] = b->bu[b->ms + r] = 1.0;
            continue;
        }
        double s = b->sqQ[o];
        const double *Jo = t->J + (size_t)o * n;
        for(j = 0; j < n; j++) a[j] = s * Jo[j];
        if(b->row_scaled[r]){
            a[n + b->row_alpha[r]] = -s * t->v[o];
            b->bl[b->ms + r] = b->bu[b->ms + r] = 0.0;
        } else {
            b->bl[b->ms + r] = b->bu[b->ms + r] = s * t->v[o];
        }
    }

    /* activity flags */
    if(first || b->start == START_COLD){
        for(i = 0; i < b->m; i++) b->sense[i] = 0;
    } else if(b->start == START_WARM){
        /* keep the box's (simple bounds') active/lower flags from the previous solve */
        for(i = 0; i < b->ms; i++) b->sense[i] = b->work.sense[i] & (DAQP_ACTIVE | DAQP_LOWER);
        for(; i < b->m; i++) b->sense[i] = 0;
    }
}

static const int MASK_BASE = DAQP_UPDATE_Rinv | DAQP_UPDATE_M | DAQP_UPDATE_v | DAQP_UPDATE_d;

static void bench_setup(Bench *b){
    DAQPProblem *qp = &b->qp;
    bench_form(b, &b->k->tk[0], 1);
    qp->n = b->nv; qp->m = b->m; qp->ms = b->ms;
    qp->H = b->H; qp->f = b->f; qp->A = b->A;
    qp->bupper = b->bu; qp->blower = b->bl; qp->sense = b->sense;
    qp->break_points = b->bp; qp->nh = b->nh;
    qp->problem_type = 0;
    daqp_default_settings(&b->settings);
    b->work.settings = &b->settings;
    int flag = setup_daqp(qp, &b->work, NULL);
    if(flag < 0){ fprintf(stderr, "setup_daqp failed: %d\n", flag); exit(3); }
    b->res.x = b->x;
    b->res.lam = NULL;
}

/* One solve: form everything again, update the LDP, solve. Returns exitflag. */
static int first_solve_done = 0;
static int bench_solve(Bench *b, const Tick *t){
    int first = !first_solve_done;
    bench_form(b, t, first);
    int mask = MASK_BASE | DAQP_UPDATE_sense;
    int e = daqp_update_ldp(mask, &b->work, &b->qp);
    first_solve_done = 1;
    if(e < 0) return 100 + (-e); /* mark update failure distinctly */
    daqp_solve(&b->res, &b->work);
    return b->res.exitflag;
}

/* ------------------------------------------------------------------ main */

static double now_ns(void){
    struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e9 + ts.tv_nsec;
}
static int cmpd(const void *a, const void *b){
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv){
    if(argc != 6){
        fprintf(stderr, "usage: %s PROBLEMS CASE again|drift cold|warm NTICKS|time\n", argv[0]);
        return 2;
    }
    Case *cs; int nc = read_cases(argv[1], &cs);
    const Case *k = NULL;
    for(int c = 0; c < nc; c++) if(!strcmp(cs[c].name, argv[2])) k = &cs[c];
    if(!k){ fprintf(stderr, "no case %s\n", argv[2]); return 2; }
    int drift;
    if(!strcmp(argv[3], "again")) drift = 0;
    else if(!strcmp(argv[3], "drift")) drift = 1;
    else { fprintf(stderr, "bad MODE\n"); return 2; }

    static Bench B;
    bench_layout(&B, k);
    if(!strcmp(argv[4], "cold")) B.start = START_COLD;
    else if(!strcmp(argv[4], "warm")) B.start = START_WARM;
    else { fprintf(stderr, "bad START\n"); return 2; }
    bench_setup(&B);

    const int nt = k->nticks;
#define TICK(s) (drift ? &k->tk[1 + (int)((s) % nt)] : &k->tk[0])

    if(!strcmp(argv[5], "time")){
        long s = 0;
        double t0 = now_ns();
        while(now_ns() - t0 < 0.5e9){ bench_solve(&B, TICK(s)); s++; }
        /* batch size: smallest power of two with a batch >= 20 us */
        long K = 1;
        for(;;){
            double a = now_ns();
            for(long i = 0; i < K; i++, s++) bench_solve(&B, TICK(s));
            if(now_ns() - a >= 20e3) break;
            K *= 2;
        }
        double med[11];
        for(int r = 0; r < 11; r++){
            long KK = K;
            double a, d;
            for(;;){ /* make sure each batch really lasts >= 20 us */
                a = now_ns();
                for(long i = 0; i < KK; i++, s++) bench_solve(&B, TICK(s));
                d = now_ns() - a;
                if(d >= 20e3) break;
                KK *= 2;
            }
            med[r] = d / KK;
        }
        qsort(med, 11, sizeof(double), cmpd);
        printf("case %s mode %s start %s batch %ld median_ns %.1f min_ns %.1f max_ns %.1f\n",
               k->name, argv[3], argv[4], K, med[5], med[0], med[10]);
        return 0;
    }

    long N = atol(argv[5]);
    int nflag = 0, flagval[32]; long flagcnt[32];
    double *lastdiff = malloc(sizeof(double) * (nt + 1));
    int *seen = calloc(nt + 1, sizeof(int));
    long outside = 0;
#ifdef COUNT_ITERS
    long iter_sum = 0;
#endif
    /* Only the last solve of each distinct tick is compared with our answer
       (the check is kept out of the other solves so it does not add to the
       per-solve instruction count). */
    const long period = drift ? nt : 1;
    for(long s = 0; s < N; s++){
        int ti = drift ? 1 + (int)(s % nt) : 0;
        const Tick *t = &k->tk[ti];
        int e = bench_solve(&B, t);
        int f;
        for(f = 0; f < nflag; f++) if(flagval[f] == e) break;
        if(f == nflag && nflag < 32){ flagval[nflag] = e; flagcnt[nflag] = 0; nflag++; }
        if(f < 32) flagcnt[f]++;
#ifdef COUNT_ITERS
        iter_sum += B.res.iter;
#endif
        if(s >= N - period){
            double d = 0;
            for(int j = 0; j < k->n; j++){
                double dj = fabs(B.x[j] - t->u[j]);
                if(dj > d || dj != dj) d = dj;
                if(B.x[j] < k->lo[j] - 1e-6 || B.x[j] > k->up[j] + 1e-6) outside++;
            }
            lastdiff[ti] = d; seen[ti] = 1;
        }
    }
    if(N > 0){
        printf("case %s mode %s start %s solves %ld m_daqp %d (ms %d) nv %d nh %d\n",
               k->name, argv[3], argv[4], N, B.m, B.ms, B.nv, B.nh);
        if((drift && N >= nt) || (!drift && N >= 1)){
            double mx = 0;
            for(int ti = 0; ti <= nt; ti++) if(seen[ti] && (lastdiff[ti] > mx || lastdiff[ti] != lastdiff[ti])) mx = lastdiff[ti];
            printf("max_abs_du %.3e\n", mx);
        }
#ifdef COUNT_ITERS
        printf("mean_daqp_iterations %.2f\n", (double)iter_sum / N);
#endif
        printf("exitflags");
        for(int f = 0; f < nflag; f++) printf(" %d:%ld", flagval[f], flagcnt[f]);
        printf("\nbox_violations(>1e-6, last solve of each tick) %ld\n", outside);
    } else {
        printf("case %s setup only (m_daqp %d, ms %d, nv %d, nh %d)\n", k->name, B.m, B.ms, B.nv, B.nh);
    }
    return 0;
}
