/* The C side of windup-capi's tests, using nothing but windup.h.
 *
 *   check_windup PROBLEMS ANSWERS
 *
 * PROBLEMS holds, per problem: "problem m n form levels" (form 0: control allocation, 1: the
 * paper's ideal command; levels 0: one weighted criterion, L > 0: L priority levels, then each
 * output's level (m numbers) and each level's scale flag (L numbers)) and then J (row-major), Q,
 * R, min, max, trim, and the setpoint (v, m numbers; or q, n numbers), whitespace-separated.
 * All problems of one size and one set of levels run in order through one handle
 * (warm-started tick after tick). For each, ANSWERS gets "answer k status iterations held",
 * then the command, then the unmet demand, then "actuator side multiplier" per held actuator,
 * then "level residual alpha limited iterations" per level and "first_limited k", for the
 * Rust test to compare with the Rust crate's answers.
 *
 * It also checks, and exits non-zero on failure: no heap allocation in any tick (malloc and
 * friends are wrapped at link time: -Wl,--wrap=malloc,...), the heap taken by windup_create
 * within windup_memory_bytes and by windup_set_priorities within windup_priority_memory_bytes,
 * every error code of the boundary, and that every handle is destroyed (valgrind
 * --leak-check=full reports leaks). */

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "windup.h"

/* Heap use, counted by the link-time wraps below. */
static size_t calls, bytes;
void *__real_malloc(size_t);
void *__real_calloc(size_t, size_t);
void *__real_realloc(void *, size_t);
int __real_posix_memalign(void **, size_t, size_t);
void *__real_aligned_alloc(size_t, size_t);
void *__wrap_malloc(size_t n) { calls++; bytes += n; return __real_malloc(n); }
void *__wrap_calloc(size_t k, size_t n) { calls++; bytes += k * n; return __real_calloc(k, n); }
void *__wrap_realloc(void *p, size_t n) { calls++; bytes += n; return __real_realloc(p, n); }
int __wrap_posix_memalign(void **p, size_t a, size_t n) { calls++; bytes += n; return __real_posix_memalign(p, a, n); }
void *__wrap_aligned_alloc(size_t a, size_t n) { calls++; bytes += n; return __real_aligned_alloc(a, n); }

static int failures;
#define CHECK(cond, ...)                                  \
    do {                                                  \
        if (!(cond)) {                                    \
            fprintf(stderr, "check_windup: " __VA_ARGS__); \
            fprintf(stderr, "\n");                        \
            failures++;                                   \
        }                                                 \
    } while (0)

static int read_doubles(FILE *f, double *dst, size_t len) {
    for (size_t i = 0; i < len; i++)
        if (fscanf(f, "%lf", &dst[i]) != 1) return 0;
    return 1;
}

/* Every error path of the boundary answers its code and crashes nothing. */
static void check_errors(void) {
    double q[2] = {1.0, 1.0}, r[3] = {0.1, 0.1, 0.1}, bad_r[3] = {0.1, -1.0, 0.1};
    WindupAllocator *h = (WindupAllocator *)1;
    CHECK(windup_create(2, 3, q, r, NULL, NULL) == WINDUP_CODE_NULL_POINTER, "null out");
    CHECK(windup_create(0, 3, q, r, NULL, &h) == WINDUP_CODE_BAD_SIZE && h == NULL, "m = 0");
    CHECK(windup_create(2, WINDUP_MAX_ACTUATORS + 1, q, r, NULL, &h) == WINDUP_CODE_BAD_SIZE, "n too big");
    CHECK(windup_create(2, 3, NULL, r, NULL, &h) == WINDUP_CODE_NULL_POINTER, "null Q");
    CHECK(windup_create(2, 3, q, bad_r, NULL, &h) == WINDUP_CODE_BAD_SETTING && h == NULL, "R < 0");
    CHECK(windup_memory_bytes(0, 3) == 0, "memory of an unsupported size");

    WindupSettings s;
    CHECK(windup_settings_default(&s) == WINDUP_CODE_OK, "default settings");
    CHECK(s.max_iterations == 0 && s.warm_start == WINDUP_WARM_START_PREVIOUS_TICK, "default values");
    s.warm_start = 99;
    CHECK(windup_create(2, 3, q, r, &s, &h) == WINDUP_CODE_BAD_SETTING, "unknown warm start");
    windup_settings_default(&s);
    s.kkt_tolerance = NAN;
    CHECK(windup_create(2, 3, q, r, &s, &h) == WINDUP_CODE_BAD_SETTING, "NaN tolerance");

    CHECK(windup_create(2, 3, q, r, NULL, &h) == WINDUP_CODE_OK && h != NULL, "create");
    double j[6] = {1, 1, 0, 0, 0, 1}, v[2] = {3, 0}, u[3] = {-7, -7, -7};
    double lo[3] = {-10, -10, -10}, hi[3] = {1, 10, 10};
    CHECK(windup_set_effectiveness(h, j, 7) == WINDUP_CODE_BAD_SETTING, "unknown layout");
    CHECK(windup_set_effectiveness(h, NULL, WINDUP_LAYOUT_ROW_MAJOR) == WINDUP_CODE_NULL_POINTER, "null J");
    CHECK(windup_set_effectiveness(h, j, WINDUP_LAYOUT_ROW_MAJOR) == WINDUP_CODE_OK, "J");
    CHECK(windup_set_actuator_limits(h, lo, hi) == WINDUP_CODE_OK, "limits");
    CHECK(windup_allocate(h, v, NULL) == WINDUP_CODE_NULL_POINTER, "null command");
    CHECK(windup_allocate(NULL, v, u) == WINDUP_CODE_NULL_POINTER, "null handle");
    double nan_v[2] = {NAN, 0};
    CHECK(windup_allocate(h, nan_v, u) == WINDUP_CODE_BAD_INPUT && u[0] == -7, "NaN setpoint writes nothing");
    double empty_lo[3] = {-10, 2, -10};
    double empty_hi[3] = {1, 1, 10};
    CHECK(windup_set_actuator_limits(h, empty_lo, empty_hi) == WINDUP_CODE_BAD_INPUT, "min above max");
    double nan_lo[3] = {-10, NAN, -10};
    CHECK(windup_set_actuator_limits(h, nan_lo, hi) == WINDUP_CODE_BAD_INPUT, "NaN min");
    double step[3] = {0.5, -1, 0.5};
    CHECK(windup_set_slew_limits(h, step) == WINDUP_CODE_BAD_SETTING, "negative slew");
    CHECK(windup_set_actuator_limits(h, lo, hi) == WINDUP_CODE_OK, "limits again");
    CHECK(windup_allocate(h, v, u) == WINDUP_CODE_OK, "tick");
    WindupHeld held;
    WindupReport rep;
    CHECK(windup_report(h, &rep) == WINDUP_CODE_OK && rep.held == 1, "one held");
    CHECK(windup_held(h, 1, &held) == WINDUP_CODE_BAD_INDEX, "held index out of range");
    CHECK(windup_held(h, 0, &held) == WINDUP_CODE_OK && held.actuator == 0 && held.side == WINDUP_SIDE_UPPER,
          "actuator 0 held at its maximum");
    CHECK(fabs(u[0] - 1.0) == 0.0 && u[0] <= hi[0], "the command at the bound, not past it");
    CHECK(strcmp(windup_code_message(WINDUP_CODE_BAD_INPUT),
                 "the tick's data has a non-finite entry or a minimum above its maximum") == 0,
          "message");
    CHECK(strcmp(windup_code_message(1234), "not a windup code") == 0, "unknown code message");

    /* A slew limit holds from the last command; the range wins where they do not meet. */
    double step_ok[3] = {0.25, 0.25, 0.25}, far[2] = {-30, 8};
    CHECK(windup_set_slew_limits(h, step_ok) == WINDUP_CODE_OK, "slew");
    double last[3];
    memcpy(last, u, sizeof last);
    CHECK(windup_allocate(h, far, u) == WINDUP_CODE_OK, "slewed tick");
    for (int i = 0; i < 3; i++)
        CHECK(fabs(u[i] - last[i]) <= 0.25, "actuator %d moved %g > 0.25 in one tick", i, fabs(u[i] - last[i]));
    CHECK(windup_reset(h) == WINDUP_CODE_OK, "reset");

    /* Priority levels: a gap, a level past m − 1, a bad scale flag are refused; a refused call
     * leaves the handle as it was; the level report needs levels. */
    WindupLevelReport level;
    int32_t first = 7;
    uint32_t gap[2] = {0, 2}, past[2] = {2, 2}, two[2] = {1, 0}, bad_flag[2] = {0, 5};
    CHECK(windup_level_report(h, 0, &level) == WINDUP_CODE_BAD_INDEX, "level report without levels");
    CHECK(windup_first_limited_level(h, &first) == WINDUP_CODE_OK && first == -1, "no levels, none limited");
    CHECK(windup_set_priorities(h, gap, NULL) == WINDUP_CODE_BAD_SETTING, "a level numbering with a gap");
    CHECK(windup_set_priorities(h, past, NULL) == WINDUP_CODE_BAD_SETTING, "a level past m - 1");
    CHECK(windup_set_priorities(h, two, bad_flag) == WINDUP_CODE_BAD_SETTING, "a scale flag of 5");
    CHECK(windup_level_report(h, 0, &level) == WINDUP_CODE_BAD_INDEX, "a refused call sets no levels");
    CHECK(windup_set_priorities(NULL, two, NULL) == WINDUP_CODE_NULL_POINTER, "null handle");
    CHECK(windup_priority_memory_bytes(2, 3, 3, 0) == 0 && windup_priority_memory_bytes(2, 3, 1, 2) == 0,
          "memory of unsupported level counts");
    /* Output 1 first: J row 1 is u2 alone, met exactly; output 0 (u0 + u1 = 3, u0 <= 1) too. */
    CHECK(windup_set_priorities(h, two, NULL) == WINDUP_CODE_OK, "two levels");
    double v2[2] = {3, 0.5};
    CHECK(windup_allocate(h, v2, u) == WINDUP_CODE_OK, "prioritised tick");
    CHECK(fabs(u[2] - 0.5) < 1e-12, "level 0 (output 1) met: u2 = %g", u[2]);
    CHECK(windup_level_report(h, 0, &level) == WINDUP_CODE_OK && level.limited == 0 && level.alpha == 1.0,
          "level 0 met");
    CHECK(windup_level_report(h, 2, &level) == WINDUP_CODE_BAD_INDEX, "level 2 of two");
    CHECK(windup_level_report(h, 1, NULL) == WINDUP_CODE_NULL_POINTER, "null level report");
    CHECK(windup_first_limited_level(h, &first) == WINDUP_CODE_OK && first == -1, "both met");
    CHECK(windup_set_priorities(h, NULL, NULL) == WINDUP_CODE_OK, "back to one criterion");
    CHECK(windup_level_report(h, 0, &level) == WINDUP_CODE_BAD_INDEX, "no levels again");
    windup_destroy(h);
    windup_destroy(NULL);
}

/* The last good tick's report, unmet demand and held actuators. */
typedef struct {
    WindupReport rep;
    double unmet[2];
    WindupHeld held[3];
} Snapshot;

static Snapshot snapshot(const WindupAllocator *h) {
    Snapshot s;
    memset(&s, 0, sizeof s);
    CHECK(windup_report(h, &s.rep) == WINDUP_CODE_OK, "report");
    CHECK(windup_unmet(h, s.unmet) == WINDUP_CODE_OK, "unmet");
    for (uint32_t k = 0; k < s.rep.held && k < 3; k++)
        CHECK(windup_held(h, k, &s.held[k]) == WINDUP_CODE_OK, "held %u", k);
    return s;
}

static int same(const Snapshot *a, const Snapshot *b) {
    return a->rep.status == b->rep.status && a->rep.iterations == b->rep.iterations &&
           a->rep.iteration_bound == b->rep.iteration_bound && a->rep.held == b->rep.held &&
           a->rep.cost == b->rep.cost && a->rep.final_clamp == b->rep.final_clamp &&
           memcmp(a->unmet, b->unmet, sizeof a->unmet) == 0 && memcmp(a->held, b->held, sizeof a->held) == 0;
}

/* A failed tick changes nothing: after a good tick that held actuators 0 and 1 and left demand
 * unmet, ticks whose finite data overflow (inside the solver: J·1e200; or only when the answer
 * is priced: a trim of 1e160, every actuator driven to a bound) fail, write no command, and
 * leave the report, the unmet demand and the held actuators as the good tick left them; the
 * next tick answers, bit for bit, what a handle that never saw the failures answers (the warm
 * start is the good tick's). With one criterion and with two priority levels. */
static void check_failed_tick(int prioritized) {
    double q[2] = {1.0, 1.0}, r[3] = {0.1, 0.1, 0.1};
    double j[6] = {1, 1, 0, 0, 0, 1}, huge[6], v[2] = {3, 0}, next[2] = {2.5, 0.3};
    double lo[3] = {-10, -10, -10}, hi[3] = {1, 1.5, 10}, zero[3] = {0, 0, 0}, far[3] = {1e160, -1e160, 1e160};
    uint32_t two[2] = {1, 0};
    for (int i = 0; i < 6; i++) huge[i] = 1e200 * j[i];
    WindupAllocator *h = NULL, *twin = NULL;
    CHECK(windup_create(2, 3, q, r, NULL, &h) == WINDUP_CODE_OK, "create");
    CHECK(windup_create(2, 3, q, r, NULL, &twin) == WINDUP_CODE_OK, "create the twin");
    if (!h || !twin) return;
    WindupAllocator *both[2] = {h, twin};
    for (int k = 0; k < 2; k++) {
        CHECK(windup_set_effectiveness(both[k], j, WINDUP_LAYOUT_ROW_MAJOR) == WINDUP_CODE_OK, "J");
        CHECK(windup_set_actuator_limits(both[k], lo, hi) == WINDUP_CODE_OK, "limits");
        if (prioritized) CHECK(windup_set_priorities(both[k], two, NULL) == WINDUP_CODE_OK, "levels");
    }
    double u[3], w[3];
    CHECK(windup_allocate(h, v, u) == WINDUP_CODE_OK && windup_allocate(twin, v, w) == WINDUP_CODE_OK, "good tick");
    Snapshot good = snapshot(h);
    CHECK(good.rep.held >= 1 && good.held[0].actuator == 0 && fabs(good.unmet[0]) > 0.1,
          "the good tick holds actuator 0 and leaves demand unmet (held %u, unmet %g)", good.rep.held,
          good.unmet[0]);
    double kept[3];
    memcpy(kept, u, sizeof kept);

    CHECK(windup_set_effectiveness(h, huge, WINDUP_LAYOUT_ROW_MAJOR) == WINDUP_CODE_OK, "a huge but finite J");
    CHECK(windup_allocate(h, v, u) == WINDUP_CODE_SOLVER_FAILED, "an overflowing J fails");
    Snapshot after = snapshot(h);
    CHECK(same(&good, &after), "the report after an overflowing J (held %u, unmet %g)", after.rep.held,
          after.unmet[0]);
    CHECK(windup_set_effectiveness(h, j, WINDUP_LAYOUT_ROW_MAJOR) == WINDUP_CODE_OK, "J again");
    CHECK(windup_set_trim(h, far) == WINDUP_CODE_OK, "a far trim");
    CHECK(windup_allocate(h, v, u) == WINDUP_CODE_SOLVER_FAILED, "an overflowing cost fails");
    after = snapshot(h);
    CHECK(same(&good, &after), "the report after an overflowing cost (held %u, unmet %g)", after.rep.held,
          after.unmet[0]);
    CHECK(memcmp(kept, u, sizeof kept) == 0, "a failed tick writes no command");
    CHECK(windup_set_trim(h, zero) == WINDUP_CODE_OK, "trim again");

    CHECK(windup_allocate(h, next, u) == WINDUP_CODE_OK && windup_allocate(twin, next, w) == WINDUP_CODE_OK,
          "next tick");
    Snapshot mine = snapshot(h), theirs = snapshot(twin);
    CHECK(memcmp(u, w, sizeof u) == 0 && same(&mine, &theirs),
          "the tick after the failures differs from the twin's (iterations %u vs %u)", mine.rep.iterations,
          theirs.rep.iterations);
    windup_destroy(h);
    windup_destroy(twin);
}

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: check_windup PROBLEMS ANSWERS\n");
        return 2;
    }
    check_errors();
    check_failed_tick(0);
    check_failed_tick(1);
    FILE *in = fopen(argv[1], "r"), *out = fopen(argv[2], "w");
    if (!in || !out) {
        fprintf(stderr, "check_windup: cannot open the files\n");
        return 2;
    }
    WindupAllocator *h = NULL;
    size_t hm = 0, hn = 0, ticks = 0, prioritized_ticks = 0, tick_calls = 0, created = 0, worst_took = 0,
           worst_stated = 1;
    double j[WINDUP_MAX_OUTPUTS * WINDUP_MAX_ACTUATORS], qw[WINDUP_MAX_OUTPUTS], rw[WINDUP_MAX_ACTUATORS];
    double lo[WINDUP_MAX_ACTUATORS], hi[WINDUP_MAX_ACTUATORS], trim[WINDUP_MAX_ACTUATORS];
    double setpoint[WINDUP_MAX_ACTUATORS], u[WINDUP_MAX_ACTUATORS], unmet[WINDUP_MAX_OUTPUTS];
    uint32_t levels[WINDUP_MAX_OUTPUTS], scaled[WINDUP_MAX_OUTPUTS];
    uint32_t h_levels[WINDUP_MAX_OUTPUTS], h_scaled[WINDUP_MAX_OUTPUTS];
    size_t m, n, nl, h_nl = 0;
    int form;
    for (int k = 0; fscanf(in, " problem %zu %zu %d %zu", &m, &n, &form, &nl) == 4; k++) {
        size_t sp = form == 0 ? m : n;
        int levels_ok = m <= WINDUP_MAX_OUTPUTS && nl <= m;
        for (size_t i = 0; levels_ok && nl > 0 && i < m + nl; i++) {
            uint32_t *dst = i < m ? &levels[i] : &scaled[i - m];
            levels_ok = fscanf(in, "%u", dst) == 1;
        }
        if (!levels_ok || m > WINDUP_MAX_OUTPUTS || n > WINDUP_MAX_ACTUATORS || !read_doubles(in, j, m * n) ||
            !read_doubles(in, qw, m) || !read_doubles(in, rw, n) || !read_doubles(in, lo, n) ||
            !read_doubles(in, hi, n) || !read_doubles(in, trim, n) || !read_doubles(in, setpoint, sp)) {
            fprintf(stderr, "check_windup: problem %d is malformed\n", k);
            return 2;
        }
        int same_levels = nl == h_nl && memcmp(levels, h_levels, nl ? m * sizeof levels[0] : 0) == 0 &&
                          memcmp(scaled, h_scaled, nl * sizeof scaled[0]) == 0;
        if (h == NULL || m != hm || n != hn || !same_levels) {
            windup_destroy(h);
            size_t before = bytes;
            CHECK(windup_create(m, n, qw, rw, NULL, &h) == WINDUP_CODE_OK, "create %zu x %zu", m, n);
            CHECK(bytes - before <= windup_memory_bytes(m, n), "%zu x %zu took %zu bytes, stated %zu", m, n,
                  bytes - before, windup_memory_bytes(m, n));
            /* The stated need is an upper bound that is not loose by more than 2x. */
            CHECK(2 * (bytes - before) >= windup_memory_bytes(m, n), "%zu x %zu took only %zu bytes, stated %zu", m,
                  n, bytes - before, windup_memory_bytes(m, n));
            if ((bytes - before) * worst_stated >= worst_took * windup_memory_bytes(m, n)) {
                worst_took = bytes - before;
                worst_stated = windup_memory_bytes(m, n);
            }
            if (nl > 0) {
                size_t n_scaled = 0;
                for (size_t l = 0; l < nl; l++) n_scaled += scaled[l];
                size_t stated = windup_priority_memory_bytes(m, n, nl, n_scaled);
                before = bytes;
                CHECK(windup_set_priorities(h, levels, scaled) == WINDUP_CODE_OK, "levels %zu x %zu", m, n);
                CHECK(bytes - before <= stated, "%zu levels on %zu x %zu took %zu bytes, stated %zu", nl, m, n,
                      bytes - before, stated);
                CHECK(2 * (bytes - before) >= stated, "%zu levels on %zu x %zu took only %zu bytes, stated %zu", nl,
                      m, n, bytes - before, stated);
                if ((bytes - before) * worst_stated >= worst_took * stated) {
                    worst_took = bytes - before;
                    worst_stated = stated;
                }
            }
            created++;
            hm = m;
            hn = n;
            h_nl = nl;
            memcpy(h_levels, levels, m * sizeof levels[0]);
            memcpy(h_scaled, scaled, nl * sizeof scaled[0]);
        }
        /* Setup calls, then the tick: the tick must not touch the heap. */
        CHECK(windup_set_effectiveness(h, j, WINDUP_LAYOUT_ROW_MAJOR) == WINDUP_CODE_OK, "J");
        CHECK(windup_set_actuator_limits(h, lo, hi) == WINDUP_CODE_OK, "limits");
        CHECK(windup_set_trim(h, trim) == WINDUP_CODE_OK, "trim");
        size_t before = calls;
        WindupCode code = form == 0 ? windup_allocate(h, setpoint, u) : windup_allocate_ideal(h, setpoint, u);
        WindupReport rep;
        code = code == WINDUP_CODE_OK ? windup_report(h, &rep) : code;
        code = code == WINDUP_CODE_OK ? windup_unmet(h, unmet) : code;
        tick_calls += calls - before;
        ticks++;
        prioritized_ticks += nl > 0;
        CHECK(code == WINDUP_CODE_OK, "problem %d: %s", k, windup_code_message(code));
        if (code != WINDUP_CODE_OK) continue;
        CHECK(rep.iterations <= rep.iteration_bound && (nl > 0 || rep.iteration_bound == windup_iteration_bound(n)),
              "problem %d: %u iterations, bound %u", k, rep.iterations, rep.iteration_bound);
        for (size_t i = 0; i < n; i++)
            CHECK(u[i] >= lo[i] && u[i] <= hi[i], "problem %d: u[%zu] = %.17g outside [%g, %g]", k, i, u[i], lo[i],
                  hi[i]);
        fprintf(out, "answer %d %d %u %u\n", k, (int)rep.status, rep.iterations, rep.held);
        for (size_t i = 0; i < n; i++) fprintf(out, "%.17g ", u[i]);
        fprintf(out, "\n");
        for (size_t i = 0; i < m; i++) fprintf(out, "%.17g ", unmet[i]);
        fprintf(out, "\n");
        for (uint32_t s = 0; s < rep.held; s++) {
            WindupHeld held;
            CHECK(windup_held(h, s, &held) == WINDUP_CODE_OK, "held %u", s);
            fprintf(out, "%u %d %.17g\n", held.actuator, (int)held.side, held.multiplier);
        }
        for (size_t l = 0; l < nl; l++) {
            WindupLevelReport level;
            CHECK(windup_level_report(h, l, &level) == WINDUP_CODE_OK, "level %zu", l);
            fprintf(out, "%zu %.17g %.17g %u %u\n", l, level.residual, level.alpha, level.limited, level.iterations);
        }
        if (nl > 0) {
            int32_t first;
            CHECK(windup_first_limited_level(h, &first) == WINDUP_CODE_OK, "first limited level");
            fprintf(out, "first_limited %d\n", (int)first);
        }
    }
    windup_destroy(h);
    fclose(in);
    fclose(out);
    CHECK(ticks > 0, "no problem read");
    CHECK(tick_calls == 0, "%zu heap allocations in %zu ticks", tick_calls, ticks);
    printf("check_windup: %zu handles (tightest: %zu of %zu stated bytes taken), %zu ticks (%zu prioritised), %zu heap "
           "allocations in them, %d failures\n",
           created, worst_took, worst_stated, ticks, prioritized_ticks, tick_calls, failures);
    return failures == 0 ? 0 : 1;
}
