/*
 * BENCHMARK BASELINE for benchmarks/qlearning.py, which times it beside the library's kernel
 * (qdsega_torch/learning/_kernels/qlearning.c) in the same run, on the same machine, so that
 * the speed-up is a ratio. The library never builds or loads it (benchmarks/qlearning_baseline.py
 * does, through the library's kernel loader). It runs the same trial in the plain way: libm's
 * exp/sin/cos/atan2, every Boltzmann weight of the row recomputed at every step, a linear
 * search of the CDF, and the paper's reward bins and coefficients (15/45 deg, 50/100/200)
 * written into the code: run it only with the default TaskConfig and the [B, n, n] Q-table.
 */
/*
 * QDSEGA tabular Q-learning on measured transition tables: one block of trials for B
 * independent experiments, parallel over experiments (pthreads).
 *
 * The reference (qdsega_torch.learning.qlearning_reference) is plain torch and calls
 * envs.task / envs.frames. Every arithmetic operation below mirrors
 * one torch op of the reference, in the same order and precision (poses, distances,
 * rewards and the Boltzmann weights in double; the Q-table in float32, each update
 * computed in double and rounded once), so both paths agree to rounding of the libm
 * functions (exp, sin, cos, atan2: <= 1 ulp) and consume the same pre-drawn uniforms.
 * Build with -ffp-contract=off (no FMA contraction) and without -ffast-math.
 *
 * Layout (all C-contiguous):
 *   Q        float32 [B, n, n]        updated in place
 *   delta    float32 [B, n, n, 3]     body-frame (dx, dy, dyaw) of going s -> a
 *   stuck    uint8   [B, n, n]
 *   fallen   uint8   [B, n, n]
 *   start    int64   [B]
 *   u        float64 [B, K, steps]    uniforms in [0, 1), one per (trial, step)
 *   side     int64   [B, K]           target side of each trial (> 0: left table)
 *   targets  float64 [2, steps+1, 2]  target xy at step t; [0]: side -1, [1]: side +1
 *   temps    float64 [K]              Boltzmann temperature of each trial
 * Outputs (row stride `out_stride` elements per experiment; the block's column 0 given):
 *   returns  float64 [B, .]   sum of rewards of the trial
 *   lengths  int64   [B, .]   steps taken
 *   gains    float64 [B, .]   d(0) - d(end), paper units
 *   term     uint8   [B, .]   1 if the trial ended by termination (reached / fallen)
 * Accumulated (+=):
 *   counts   int64 [B, n, n]  times action a was taken in state s
 *   bearings int64 [B, 3]     steps with bearing after the step > 15 deg (left),
 *                             in [-15, 15] (ahead), < -15 (right)
 */
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>

#define QL_PI 3.141592653589793238462643383279502884
#define QL_TWO_PI (2.0 * QL_PI)
/* torch.rad2deg multiplies by this double constant (M_180_PI). */
#define QL_180_PI 57.295779513082320876798154814105170332405472466564321549160243861

typedef struct {
    int64_t B, n, K, steps;
    float *Q;
    const float *delta;
    const uint8_t *stuck, *fallen;
    const int64_t *start;
    const double *u;
    const int64_t *side;
    const double *targets;
    const double *temps;
    double alpha, gamma, head, unit_m, reach, penalty;
    int reward_kind; /* 0: progress, 1: adjusted */
    double *returns;
    int64_t *lengths;
    double *gains;
    uint8_t *term;
    int64_t out_stride;
    int64_t *counts;
    int64_t *bearings;
    int64_t next; /* work counter (atomic) */
    int failed;
} ql_args;

/* torch.remainder(a, b) for b > 0: fmod, then shift into [0, b). */
static inline double ql_remainder(double a, double b) {
    double m = fmod(a, b);
    if (m != 0.0 && ((b < 0.0) != (m < 0.0))) m += b;
    return m;
}

/* envs.frames.wrap_angle */
static inline double ql_wrap(double angle) {
    return ql_remainder(angle + QL_PI, QL_TWO_PI) - QL_PI;
}

/* envs.task.observe_target given cos/sin of the pose's yaw. */
static inline void ql_observe(double x, double y, double yaw, double c, double s, const double *tg,
                              double head, double unit_m, double *dist, double *bearing_deg) {
    double hx = x + head * c;
    double hy = y + head * s;
    double tx = tg[0] - hx;
    double ty = tg[1] - hy;
    *dist = sqrt(tx * tx + ty * ty) / unit_m;
    double wa = atan2(ty, tx);
    double b = ql_remainder(wa - yaw + QL_PI, QL_TWO_PI) - QL_PI;
    *bearing_deg = b * QL_180_PI;
}

static void ql_experiment(const ql_args *A, int64_t b, double *w) {
    const int64_t n = A->n, K = A->K, steps = A->steps;
    float *Qb = A->Q + b * n * n;
    const float *Db = A->delta + b * n * n * 3;
    const uint8_t *Sb = A->stuck + b * n * n;
    const uint8_t *Fb = A->fallen + b * n * n;
    int64_t *Cb = A->counts + b * n * n;
    int64_t *Bb = A->bearings + b * 3;
    const double alpha = A->alpha, gamma = A->gamma, head = A->head, unit_m = A->unit_m;
    const double reach = A->reach, penalty = A->penalty;
    const int adjusted = A->reward_kind == 1;

    for (int64_t k = 0; k < K; ++k) {
        const double *tg = A->targets + (A->side[b * K + k] > 0 ? 1 : 0) * (steps + 1) * 2;
        const double *ub = A->u + (b * K + k) * steps;
        const double T = A->temps[k];
        int64_t s = A->start[b];
        double x = 0.0, y = 0.0, yaw = 0.0;
        double c = cos(yaw), sn = sin(yaw);
        double d_prev, bearing;
        ql_observe(x, y, yaw, c, sn, tg, head, unit_m, &d_prev, &bearing);
        const double d0 = d_prev;
        double ret = 0.0;
        int64_t len = 0;
        int terminated = 0;

        for (int64_t t = 0; t < steps; ++t) {
            /* Boltzmann over Q[s, :] / T by inverse CDF */
            const float *row = Qb + s * n;
            float m = row[0];
            for (int64_t a = 1; a < n; ++a)
                if (row[a] > m) m = row[a];
            const double md = (double)m;
            double cum = 0.0;
            for (int64_t a = 0; a < n; ++a) {
                cum += exp(((double)row[a] - md) / T);
                w[a] = cum;
            }
            const double xu = ub[t] * cum;
            int64_t a = 0;
            while (a < n - 1 && w[a] <= xu) ++a;

            /* envs.frames.compose */
            const int64_t sa = s * n + a;
            const double dx = (double)Db[sa * 3 + 0];
            const double dy = (double)Db[sa * 3 + 1];
            const double dyaw = (double)Db[sa * 3 + 2];
            const double nx = x + c * dx - sn * dy;
            const double ny = y + sn * dx + c * dy;
            const double nyaw = ql_wrap(yaw + dyaw);
            const double nc = cos(nyaw), ns = sin(nyaw);

            double d;
            ql_observe(nx, ny, nyaw, nc, ns, tg + (t + 1) * 2, head, unit_m, &d, &bearing);

            /* envs.task rewards */
            const int is_stuck = Sb[sa] != 0;
            const double gain = d_prev - d;
            double r;
            if (is_stuck) {
                r = penalty;
            } else if (!adjusted) {
                r = 100.0 * gain;
            } else if (bearing >= -15.0 && bearing <= 15.0) {
                r = 100.0 * gain;
            } else if ((bearing >= -45.0 && bearing < -15.0) || (bearing > 15.0 && bearing <= 45.0)) {
                r = gain >= 0.0 ? 50.0 * gain : 200.0 * gain;
            } else {
                r = penalty;
            }
            /* envs.task.is_terminated */
            const int term = (d <= reach) || (Fb[sa] != 0);

            /* one-step Q-learning */
            const float *next = Qb + a * n;
            float mx = next[0];
            for (int64_t j = 1; j < n; ++j)
                if (next[j] > mx) mx = next[j];
            const double boot = term ? 0.0 : (double)mx;
            const double q = (double)Qb[sa];
            const double nq = q + alpha * (r + gamma * boot - q);
            Qb[sa] = (float)nq;

            Cb[sa] += 1;
            if (bearing > 15.0)
                Bb[0] += 1;
            else if (bearing < -15.0)
                Bb[2] += 1;
            else
                Bb[1] += 1;
            ret += r;
            len += 1;
            s = a;
            x = nx;
            y = ny;
            yaw = nyaw;
            c = nc;
            sn = ns;
            d_prev = d;
            if (term) {
                terminated = 1;
                break;
            }
        }
        const int64_t o = b * A->out_stride + k;
        A->returns[o] = ret;
        A->lengths[o] = len;
        A->gains[o] = d0 - d_prev;
        A->term[o] = (uint8_t)terminated;
    }
}

static void *ql_worker(void *p) {
    ql_args *A = (ql_args *)p;
    double *w = (double *)malloc(sizeof(double) * (size_t)(A->n > 0 ? A->n : 1));
    if (!w) {
        __atomic_store_n(&A->failed, 1, __ATOMIC_SEQ_CST);
        return NULL;
    }
    for (;;) {
        int64_t b = __atomic_fetch_add(&A->next, 1, __ATOMIC_RELAXED);
        if (b >= A->B) break;
        ql_experiment(A, b, w);
    }
    free(w);
    return NULL;
}

/* Returns 0 on success, -1 if scratch memory could not be allocated. */
int qdsega_qlearn_block(int64_t B, int64_t n, int64_t K, int64_t steps, float *Q, const float *delta,
                        const uint8_t *stuck, const uint8_t *fallen, const int64_t *start, const double *u,
                        const int64_t *side, const double *targets, const double *temps, double alpha,
                        double gamma, double head, double unit_m, double reach, double penalty,
                        int reward_kind, double *returns, int64_t *lengths, double *gains, uint8_t *term,
                        int64_t out_stride, int64_t *counts, int64_t *bearings, int num_threads) {
    ql_args A = {B,       n,     K,       steps,  Q,     delta, stuck,   fallen,      start,
                 u,       side,  targets, temps,  alpha, gamma, head,    unit_m,      reach,
                 penalty, reward_kind,    returns, lengths, gains, term, out_stride, counts,
                 bearings, 0,    0};
    if (num_threads > B) num_threads = (int)B;
    if (num_threads < 1) num_threads = 1;
    pthread_t tids[256];
    if (num_threads > 256) num_threads = 256;
    int started = 0;
    for (int i = 1; i < num_threads; ++i) {
        if (pthread_create(&tids[started], NULL, ql_worker, &A) != 0) break;
        ++started;
    }
    ql_worker(&A); /* the calling thread works too */
    for (int i = 0; i < started; ++i) pthread_join(tids[i], NULL);
    return A.failed ? -1 : 0;
}

/* Lets the loader check that it got the library it expects. */
int qdsega_qlearn_abi_version(void) { return 1; }
