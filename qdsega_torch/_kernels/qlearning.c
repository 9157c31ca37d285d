/*
 * QDSEGA tabular Q-learning on measured transition tables: one block of trials for B
 * independent experiments, parallel over experiments (pthreads).
 *
 * This is the fast path of qdsega_torch.qlearning.learn(); the reference path there is
 * plain torch and calls envs.task / envs.frames. Every arithmetic operation below mirrors
 * one torch op of the reference, in the same order and precision (poses, distances,
 * rewards and the Boltzmann weights in double; the Q-table in float32, each update
 * computed in double and rounded once), so both paths agree to rounding of the libm
 * functions (exp, sin, cos, atan2: <= 1 ulp) and consume the same pre-drawn uniforms.
 * Build with -ffp-contract=off (no FMA contraction) and without -ffast-math.
 * Every threshold and coefficient comes from envs.task.TaskConfig through ql_block (no task
 * literals here).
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
 *   bearings int64 [B, 3]     steps with bearing after the step > ahead_bin_deg (left),
 *                             in [-ahead_bin_deg, ahead_bin_deg] (ahead), below (right)
 */
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>

#define QL_PI 3.141592653589793238462643383279502884
#define QL_TWO_PI (2.0 * QL_PI)
/* torch.rad2deg multiplies by this double constant (M_180_PI). */
#define QL_180_PI 57.295779513082320876798154814105170332405472466564321549160243861

/* envs.task.RewardKind (a test checks that the values agree). */
enum ql_reward { QL_REWARD_PROGRESS = 0, QL_REWARD_ADJUSTED = 1 };

/*
 * All arguments of qdsega_qlearn_block, mirrored field by field (same names, same order) by
 * qdsega_torch.qlearning_fast.QLBlock (a ctypes.Structure; a test parses this struct and
 * compares it, and qdsega_qlearn_block_size() lets the loader check sizeof).
 * Types used here: int64_t, double, pointers (one field per line).
 */
typedef struct ql_block {
    /* sizes */
    int64_t B;           /* experiments */
    int64_t n;           /* individuals (states = actions) */
    int64_t K;           /* trials in this block */
    int64_t steps;       /* steps per trial */
    int64_t num_sectors; /* target sectors in the state (1: the paper's posture-only state) */
    /* inputs (layout in the header comment) */
    float *Q;
    const float *delta;
    const uint8_t *stuck;
    const uint8_t *fallen;
    const int64_t *start;
    const double *u;
    const int64_t *side;
    const double *targets;
    const double *temps;
    /* Q-learning */
    double alpha;
    double gamma;
    /* the task: envs.task.TaskConfig, field by field */
    double head_offset_m;
    double unit_m;
    double reach_radius;
    double stuck_penalty;
    double ahead_bin_deg;
    double side_bin_deg;
    double ahead_coef;
    double side_approach_coef;
    double side_recede_coef;
    double progress_coef;
    int64_t reward_kind; /* enum ql_reward */
    /* outputs */
    double *returns;
    int64_t *lengths;
    double *gains;
    uint8_t *term;
    int64_t out_stride;
    int64_t *counts;
    int64_t *bearings;
    /* threads */
    int64_t num_threads;
} ql_block;

/* What the worker threads share: the arguments and a work counter. */
typedef struct {
    const ql_block *A;
    int64_t next; /* next experiment to run (atomic) */
    int failed;
} ql_work;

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

static void ql_experiment(const ql_block *A, int64_t b, double *w) {
    const int64_t n = A->n, K = A->K, steps = A->steps;
    float *Qb = A->Q + b * n * n;
    const float *Db = A->delta + b * n * n * 3;
    const uint8_t *Sb = A->stuck + b * n * n;
    const uint8_t *Fb = A->fallen + b * n * n;
    int64_t *Cb = A->counts + b * n * n;
    int64_t *Bb = A->bearings + b * 3;
    const double alpha = A->alpha, gamma = A->gamma, head = A->head_offset_m, unit_m = A->unit_m;
    const double reach = A->reach_radius, penalty = A->stuck_penalty;
    const double inner = A->ahead_bin_deg, outer = A->side_bin_deg;
    const double ahead_coef = A->ahead_coef, progress_coef = A->progress_coef;
    const double approach_coef = A->side_approach_coef, recede_coef = A->side_recede_coef;
    const int adjusted = A->reward_kind == QL_REWARD_ADJUSTED;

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
                r = progress_coef * gain;
            } else if (bearing >= -inner && bearing <= inner) {
                r = ahead_coef * gain;
            } else if ((bearing >= -outer && bearing < -inner) || (bearing > inner && bearing <= outer)) {
                r = gain >= 0.0 ? approach_coef * gain : recede_coef * gain;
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
            if (bearing > inner)
                Bb[0] += 1;
            else if (bearing < -inner)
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
    ql_work *W = (ql_work *)p;
    const ql_block *A = W->A;
    double *w = (double *)malloc(sizeof(double) * (size_t)(A->n > 0 ? A->n : 1));
    if (!w) {
        __atomic_store_n(&W->failed, 1, __ATOMIC_SEQ_CST);
        return NULL;
    }
    for (;;) {
        int64_t b = __atomic_fetch_add(&W->next, 1, __ATOMIC_RELAXED);
        if (b >= A->B) break;
        ql_experiment(A, b, w);
    }
    free(w);
    return NULL;
}

/* Returns 0 on success, -1 if scratch memory could not be allocated, -2 for bad arguments. */
int qdsega_qlearn_block(const ql_block *A) {
    if (A->num_sectors != 1) return -2; /* target-aware states: not implemented yet */
    if (A->reward_kind != QL_REWARD_PROGRESS && A->reward_kind != QL_REWARD_ADJUSTED) return -2;
    ql_work W = {A, 0, 0};
    int64_t num_threads = A->num_threads;
    if (num_threads > A->B) num_threads = A->B;
    if (num_threads < 1) num_threads = 1;
    pthread_t tids[256];
    if (num_threads > 256) num_threads = 256;
    int started = 0;
    for (int64_t i = 1; i < num_threads; ++i) {
        if (pthread_create(&tids[started], NULL, ql_worker, &W) != 0) break;
        ++started;
    }
    ql_worker(&W); /* the calling thread works too */
    for (int i = 0; i < started; ++i) pthread_join(tids[i], NULL);
    return W.failed ? -1 : 0;
}

/* Lets the loader check that it got the library it expects. */
int qdsega_qlearn_abi_version(void) { return 2; }

/* sizeof(ql_block), checked against ctypes.sizeof(QLBlock) by the loader. */
int64_t qdsega_qlearn_block_size(void) { return (int64_t)sizeof(ql_block); }
