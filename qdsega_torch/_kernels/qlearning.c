/*
 * QDSEGA tabular Q-learning on measured transition tables: one block of trials for B
 * independent experiments, parallel over experiments (pthreads).
 *
 * This is the fast path of qdsega_torch.qlearning.learn(); the reference path
 * (qlearning_reference.py) is plain torch and calls envs.task.task_step. The arithmetic
 * mirrors the reference's, in the same order and precision (poses, distances, rewards and
 * the Boltzmann weights in double; the Q-table in float32, each update computed in double and
 * rounded once), and consumes the same pre-drawn uniforms. Where it does the work differently
 * for speed, it says so and why the result is the reference's: the draw from approximate weights
 * kept per row, checked against a proven error bound, with the exact draw where the bound cannot
 * decide (ql_draw; its exact exp ql_exp_core is < 1 ulp like torch's), bearing bins without atan2
 * (ql_classify, exact fallback near the edges), per-experiment counters (no cache lines shared
 * between threads).
 * Build with -ffp-contract=off (no implicit FMA contraction; the exp's explicit fma() calls
 * are exactly rounded) and without -ffast-math.
 * Every threshold and coefficient comes from envs.task.TaskConfig through ql_block (no task
 * literals here).
 *
 * Layout (all C-contiguous; S = num_sectors, the target sectors in the state):
 *   Q        float32 [B, S*n, n]      updated in place; row = sector * n + posture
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
 *   counts   int64 [B, S*n, n]  times action a was taken in state (row) x
 *   bearings int64 [B, 3]     steps with bearing after the step > ahead_bin_deg (left),
 *                             in [-ahead_bin_deg, ahead_bin_deg] (ahead), below (right)
 */
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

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
    int64_t num_sectors; /* target sectors in the state: 1 (the paper's posture-only state), 3 or 5 */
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

/* torch.remainder(a, b) for b > 0: fmod, then shift into [0, b). For |a| <= 2b the fmod is
 * done by one exact subtraction (Sterbenz: b/2 <= |a| <= 2b makes |a| - b exact), which is
 * what fmod returns there; libm's fmod only beyond. */
static inline double ql_remainder(double a, double b) {
    double m;
    if (a >= 0.0) {
        m = a < b ? a : (a <= 2.0 * b ? a - b : fmod(a, b));
    } else {
        m = a > -b ? a : (a >= -2.0 * b ? a + b : fmod(a, b));
    }
    if (m != 0.0 && ((b < 0.0) != (m < 0.0))) m += b;
    return m;
}

/* envs.frames.wrap_angle */
static inline double ql_wrap(double angle) {
    return ql_remainder(angle + QL_PI, QL_TWO_PI) - QL_PI;
}

/* envs.task.observe_target's bearing (degrees) of the head-to-target vector (tx, ty) seen
 * from yaw: the reference formula, operation by operation. */
static inline double ql_bearing_deg(double tx, double ty, double yaw) {
    double wa = atan2(ty, tx);
    double b = ql_remainder(wa - yaw + QL_PI, QL_TWO_PI) - QL_PI;
    return b * QL_180_PI;
}

/* Bearing classes of one step: where L_z lies against the ahead and side bins. */
enum { QL_AHEAD = 0, QL_SIDE = 1, QL_OUTSIDE = 2 };
typedef struct {
    int bin;  /* QL_AHEAD: |L_z| <= ahead_bin_deg; QL_SIDE: ahead < |L_z| <= side; QL_OUTSIDE */
    int left; /* L_z > 0 (meaningful outside the ahead bin) */
} ql_class;

/* The bin thresholds as unit vectors: (cos, sin) of ahead_bin_deg and side_bin_deg. */
typedef struct {
    double ci, si, co, so;
    double inner, outer; /* degrees, for the exact path */
} ql_bins;

/* Relative margin under which the cheap classification defers to the exact formula:
 * the body-frame cross products below and atan2 + remainder each carry a few ulp of
 * rounding (~1e-15 rad), so outside 1e-9 rad of a bin edge (or of the +/-180 deg seam)
 * both give the same class. */
#define QL_GUARD 1e-9

/* Classify L_z without atan2: rotate the head-to-target vector (tx, ty) into the body frame
 * (bx ahead, by left) with the pose's (c, s) and compare phi = |L_z| in [0, pi] with each
 * bin edge theta through the sign of sin(phi - theta) ~ cos(theta) |by| - sin(theta) bx.
 * Within QL_GUARD of an edge (or of the seam behind the robot, where the sign of L_z is
 * decided by rounding) the reference formula decides, so the classes are the reference's. */
static inline ql_class ql_classify(double tx, double ty, double yaw, double c, double s, double norm,
                                   const ql_bins *bins) {
    const double bx = c * tx + s * ty;
    const double by = c * ty - s * tx;
    const double aby = fabs(by);
    const double x_in = bins->ci * aby - bins->si * bx;
    const double x_out = bins->co * aby - bins->so * bx;
    const double g = QL_GUARD * norm;
    ql_class k;
    if (fabs(x_in) > g && fabs(x_out) > g && !(bx < 0.0 && aby <= g) && norm > 0.0) {
        k.bin = x_in < 0.0 ? QL_AHEAD : (x_out < 0.0 ? QL_SIDE : QL_OUTSIDE);
        k.left = by > 0.0;
        return k;
    }
    const double deg = ql_bearing_deg(tx, ty, yaw);
    const double inner = bins->inner, outer = bins->outer;
    if (deg >= -inner && deg <= inner)
        k.bin = QL_AHEAD;
    else if ((deg >= -outer && deg < -inner) || (deg > inner && deg <= outer))
        k.bin = QL_SIDE;
    else
        k.bin = QL_OUTSIDE;
    k.left = deg > 0.0;
    return k;
}

/* envs.task.target_sector from the step's classes: 3 sectors left / ahead / right, 5 sectors
 * far-left / left / ahead / right / far-right (the side bins' outer edge splits them). */
static inline int64_t ql_sector(ql_class k, int64_t num_sectors) {
    if (num_sectors == 3) return k.bin == QL_AHEAD ? 1 : (k.left ? 0 : 2);
    if (num_sectors == 5) return k.bin == QL_AHEAD ? 2 : (k.bin == QL_SIDE ? (k.left ? 1 : 3) : (k.left ? 0 : 4));
    return 0;
}

/*
 * The exact exp of the reference's Boltzmann weights, for the draws that need it (ql_draw_exact),
 * inlined (a libm call per weight was most of the step's time before):
 * x = (128 k + j) ln2 / 128 + r with |r| <= ln2 / 256, exp(x) = 2^k 2^(j/128) e^r, with
 * 2^(j/128) from a table held as hi + lo (from long double exp2l at first use) and
 * e^r - 1 by its degree-5 Taylor polynomial (truncation < 3e-18), with fused multiply-adds
 * (explicit fma(): -ffp-contract=off still holds for everything else). Error < 1 ulp; it differs
 * from glibc's (correctly rounded almost always) in about 1 case in 800, by 1 ulp, as torch's
 * SLEEF exp (<= 1 ulp), which the reference uses, does. See qlearning.py's docstring for what
 * that means for the draws. Valid for -708 <= x <= 0 (2^k normal); below, libm decides.
 */
#define QL_EXP_MIN (-708.0)
#define QL_EXP_N 128
static double ql_exp2_hi[QL_EXP_N], ql_exp2_lo[QL_EXP_N];
static pthread_once_t ql_exp_once = PTHREAD_ONCE_INIT;
static void ql_select_approx(void);
static void ql_exp_init(void) {
    ql_select_approx();
    for (int j = 0; j < QL_EXP_N; ++j) {
        const long double v = exp2l((long double)j / QL_EXP_N);
        ql_exp2_hi[j] = (double)v;
        ql_exp2_lo[j] = (double)(v - (long double)ql_exp2_hi[j]);
    }
}

/* fma() is exactly rounded wherever it runs, so the results do not depend on the clone the
 * loader picks: the "fma" clone uses the instruction, the default one libm's fma. */
#if defined(__x86_64__) && defined(__linux__) && defined(__GNUC__) && !defined(__clang__)
#define QL_MULTIVERSION __attribute__((target_clones("fma", "default")))
#else
#define QL_MULTIVERSION
#endif

static inline __attribute__((always_inline)) double ql_exp_core(double x) {
    const double shift = 0x1.8p52;
    const double kd_s = fma(x, 0x1.71547652b82fep+7, shift); /* x 128 / ln2 rounded to an integer, + shift */
    const double kd = kd_s - shift;
    /* r = x - kd ln2 / 128, ln2 / 128 as hi + lo */
    const double r = fma(kd, -0x1.cf79abc9e3b3ap-47, fma(kd, -0x1.62e42fefa0000p-8, x));
    int64_t kbits, sbits;
    memcpy(&kbits, &kd_s, sizeof kbits);
    memcpy(&sbits, &shift, sizeof sbits);
    const int64_t k = kbits - sbits; /* = kd, from the low bits of kd_s */
    const int64_t j = k & (QL_EXP_N - 1);
    const double r2 = r * r;
    const double q = fma(r2, fma(r2, fma(r, 1.0 / 120, 1.0 / 24), fma(r, 1.0 / 6, 0.5)), r); /* e^r - 1 */
    const int64_t scale_bits = ((k >> 7) + 1023) << 52; /* arithmetic shift: floor(k / 128) */
    double scale;
    memcpy(&scale, &scale_bits, sizeof scale);
    const double th = ql_exp2_hi[j];
    return (th + fma(th, q, ql_exp2_lo[j])) * scale;
}

/*
 * Approximate weights, to find the drawn action fast: w~ = exp(max(x, -80)), x = (q - md) / T taken
 * as (q - md) * (1 / T), x = k ln2 + r (|r| <= ln2 / 2), e^r by its degree-6 Taylor polynomial
 * (Estrin's scheme: a short dependency chain). For x <= 0, |w~ - w| <= QL_APPROX_REL w +
 * QL_APPROX_ABS; in double (this scalar path) the truncation is < 1.7e-7 e^r, the roundings and
 * 1 / T's ~1e-14 relative, the clamp < e^-80 absolute; the AVX2 path's float32 is below. A test
 * checks the bound for both paths on random rows. Which action is drawn never depends on these
 * numbers: ql_draw only accepts an action when the sampled point is so far inside its CDF
 * interval that the exact weights give the same one (else ql_draw_exact decides).
 */
#define QL_APPROX_MIN (-80.0)
#define QL_APPROX_REL 0x1p-19
#define QL_APPROX_ABS 0x1p-23
#define QL_LOG2E 0x1.71547652b82fep0
#define QL_LN2 0x1.62e42fefa39efp-1

static inline double ql_approx_exp(double x) {
    const double shift = 0x1.8p52;
    if (!(x >= QL_APPROX_MIN)) x = QL_APPROX_MIN;
    const double kd_s = x * QL_LOG2E + shift; /* round to nearest, + shift */
    const double kd = kd_s - shift;
    const double r = x - kd * QL_LN2;
    const double r2 = r * r;
    const double p = ((1.0 + r) + r2 * (0.5 + r * (1.0 / 6))) + (r2 * r2) * ((1.0 / 24 + r * (1.0 / 120)) + r2 * (1.0 / 720));
    int64_t kbits, sbits;
    memcpy(&kbits, &kd_s, sizeof kbits);
    memcpy(&sbits, &shift, sizeof sbits);
    const int64_t bits = (kbits - sbits + 1023) << 52;
    double scale;
    memcpy(&scale, &bits, sizeof scale);
    return p * scale;
}

#define QL_BLOCK 8

/*
 * What the draw keeps of a row's weights w besides them: bsum[j], the sum of block j of
 * QL_BLOCK weights, and P[j] = bsum[0] + ... + bsum[j] (so the CDF at a, a in block j, is
 * P[j-1] + the weights of block j up to a, summed when a draw needs them). An update of w[a]
 * redoes a's block sum and P from its block on.
 */
static inline double ql_sum_block(const double *w, int64_t a0, int64_t n) {
    if (a0 + QL_BLOCK <= n) /* a tree: a shorter chain of adds than left to right */
        return ((w[a0] + w[a0 + 1]) + (w[a0 + 2] + w[a0 + 3])) + ((w[a0 + 4] + w[a0 + 5]) + (w[a0 + 6] + w[a0 + 7]));
    double s = 0.0;
    for (int64_t a = a0; a < n; ++a) s += w[a];
    return s;
}

/* P[j] = bsum[0] + ... + bsum[j] for j >= j0 (P below j0 is kept). */
static inline void ql_block_prefix(const double *bsum, int64_t nb, int64_t j0, double *P) {
    double c = j0 > 0 ? P[j0 - 1] : 0.0;
    for (int64_t j = j0; j < nb; ++j) {
        c += bsum[j];
        P[j] = c;
    }
}

/* After an update of a weight in block j0: its block sum, and P from j0 on. */
static inline void ql_prefix_from(const double *w, int64_t n, int64_t j0, double *bsum, double *P) {
    bsum[j0] = ql_sum_block(w, j0 * QL_BLOCK, n);
    ql_block_prefix(bsum, (n + QL_BLOCK - 1) / QL_BLOCK, j0, P);
}

/* bsum and P of a whole row. */
static inline void ql_prefix_row(const double *w, int64_t n, double *bsum, double *P) {
    const int64_t nb = (n + QL_BLOCK - 1) / QL_BLOCK;
    for (int64_t j = 0; j < nb; ++j) bsum[j] = ql_sum_block(w, j * QL_BLOCK, n);
    ql_block_prefix(bsum, nb, 0, P);
}

/* A row's approximate weights w[a]. */
static void ql_weights_scalar(const float *row, int64_t n, double md, double inv_t, double *w) {
    for (int64_t a = 0; a < n; ++a) w[a] = ql_approx_exp(((double)row[a] - md) * inv_t);
}

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#define QL_HAVE_AVX2_PATH 1
/*
 * The AVX2 path computes the same approximation in float32, eight lanes per vector (twice the
 * lanes of double for the same work): x = (q - md) * (1 / T) in float (three roundings:
 * |x~ - x| <= 3.001 2^-24 |x|, so |e^x~ - e^x| <= 3.001 2^-24 |x| e^x <= 2^-24.2 (|x| e^x <= 1/e),
 * within QL_APPROX_ABS), x = k ln2 + r with ln2 as Cody-Waite hi + lo (exact k hi for |k| <= 116),
 * e^r by the same degree-6 polynomial in float with FMAs (truncation 1.7e-7, roundings a few
 * float ulp: relative < QL_APPROX_REL = 2^-19 = 1.9e-6; the test measures ~3e-7).
 */
typedef struct {
    __m256 shift, lowest, md, inv_t, log2e, nln2_hi, nln2_lo, one, c2, c3, c4, c5, c6;
    __m256i ebias;
} ql_approx_consts;

/* ql_approx_exp's approximation on eight float lanes. */
__attribute__((target("avx2,fma"))) static inline __m256 ql_approx8(__m256 q, const ql_approx_consts *K) {
    __m256 x = _mm256_mul_ps(_mm256_sub_ps(q, K->md), K->inv_t);
    x = _mm256_max_ps(x, K->lowest);
    const __m256 kd_s = _mm256_fmadd_ps(x, K->log2e, K->shift);
    const __m256 kd = _mm256_sub_ps(kd_s, K->shift);
    const __m256 r = _mm256_fmadd_ps(kd, K->nln2_lo, _mm256_fmadd_ps(kd, K->nln2_hi, x));
    const __m256 r2 = _mm256_mul_ps(r, r);
    const __m256 lo = _mm256_fmadd_ps(r2, _mm256_fmadd_ps(r, K->c3, K->c2), _mm256_add_ps(r, K->one));
    const __m256 hi = _mm256_fmadd_ps(r2, K->c6, _mm256_fmadd_ps(r, K->c5, K->c4));
    const __m256 p = _mm256_fmadd_ps(_mm256_mul_ps(r2, r2), hi, lo);
    const __m256i k = _mm256_sub_epi32(_mm256_castps_si256(kd_s), _mm256_castps_si256(K->shift));
    return _mm256_mul_ps(p, _mm256_castsi256_ps(_mm256_slli_epi32(_mm256_add_epi32(k, K->ebias), 23)));
}

/* Eight float weights as doubles in w[0..8). */
__attribute__((target("avx2,fma"))) static inline void ql_store8(__m256 v, double *w) {
    _mm256_storeu_pd(w, _mm256_cvtps_pd(_mm256_castps256_ps128(v)));
    _mm256_storeu_pd(w + 4, _mm256_cvtps_pd(_mm256_extractf128_ps(v, 1)));
}

/* ql_weights_scalar's contract (weights within the same bounds), eight per vector. */
__attribute__((target("avx2,fma")))
static void ql_weights_avx2(const float *row, int64_t n, double md, double inv_t, double *w) {
    ql_approx_consts K;
    K.shift = _mm256_set1_ps(0x1.8p23f);
    K.lowest = _mm256_set1_ps((float)QL_APPROX_MIN);
    K.md = _mm256_set1_ps((float)md); /* md is a float (the row's max) */
    K.inv_t = _mm256_set1_ps((float)inv_t);
    K.log2e = _mm256_set1_ps(0x1.715476p0f);
    K.nln2_hi = _mm256_set1_ps(-0.693359375f);
    K.nln2_lo = _mm256_set1_ps(2.12194440e-4f);
    K.one = _mm256_set1_ps(1.0f);
    K.c2 = _mm256_set1_ps(0.5f);
    K.c3 = _mm256_set1_ps(1.0f / 6);
    K.c4 = _mm256_set1_ps(1.0f / 24);
    K.c5 = _mm256_set1_ps(1.0f / 120);
    K.c6 = _mm256_set1_ps(1.0f / 720);
    K.ebias = _mm256_set1_epi32(127);
    int64_t a = 0;
    for (; a + 8 <= n; a += 8) ql_store8(ql_approx8(_mm256_loadu_ps(row + a), &K), w + a);
    if (a < n) { /* the tail through a padded copy (no read past the row) */
        float q[8];
        double out[8];
        for (int i = 0; i < 8; ++i) q[i] = a + i < n ? row[a + i] : (float)md;
        ql_store8(ql_approx8(_mm256_loadu_ps(q), &K), out);
        for (int64_t i = 0; a + i < n; ++i) w[a + i] = out[i];
    }
}
#endif

/* Chosen once (ql_exp_init): the AVX2 path where the CPU has it. The draws are the same either way. */
static void (*ql_weights)(const float *, int64_t, double, double, double *) = ql_weights_scalar;

static void ql_select_approx(void) {
#ifdef QL_HAVE_AVX2_PATH
    __builtin_cpu_init();
    if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) ql_weights = ql_weights_avx2;
#endif
}

/* A row's approximate weights and their prefix sums. */
static void ql_fill_row(const float *row, int64_t n, double md, double inv_t, double *w, double *bsum, double *P) {
    ql_weights(row, n, md, inv_t, w);
    ql_prefix_row(w, n, bsum, P);
}

/*
 * Per-experiment scratch: the approximate Boltzmann weights of each row, kept between steps.
 * Within a trial T is fixed, so row x's weights change only where a step updates Q[x, a]
 * (x: the state's row): that entry's weight, with its block sum and P, is redone at the row's
 * next draw (dirty, ql_redo_entry); if the update changes the row's max, the whole row is.
 */
typedef struct {
    double *w;        /* [S*n, n] approximate weights */
    double *bsum;     /* [S*n, nb] sums of blocks of QL_BLOCK weights, nb = ceil(n / QL_BLOCK) */
    double *P;        /* [S*n, nb] sums of blocks 0..j */
    double *c;        /* [n] the reference's cumsum, for the draws that need it */
    float *rowmax;    /* [S*n] max_a Q[x, a] (valid across trials) */
    int64_t *stamp;   /* [S*n] trial whose T the row's weights use (-1: none) */
    int64_t *dirty;   /* [S*n] the entry whose weight an update left to redo (-1: none) */
} ql_scratch;

/* Redo the weight of entry e of row x (after an update of Q[x, e]) and the row's sums. A step's
 * update leaves this to the row's next draw in the trial (rows a trial does not revisit are
 * refilled at the next trial anyway: about half of them at the schedule's start). */
static inline void ql_redo_entry(ql_scratch *S, int64_t x, const float *row, int64_t n, int64_t nb, double inv_t) {
    const int64_t e = S->dirty[x];
    double *ws = S->w + x * n;
    ws[e] = ql_approx_exp(((double)row[e] - (double)S->rowmax[x]) * inv_t);
    ql_prefix_from(ws, n, e / QL_BLOCK, S->bsum + x * nb, S->P + x * nb);
    S->dirty[x] = -1;
}

/* The reference's draw, exactly: w[a] = exp((row[a] - md) / T), c = cumsum(w) left to right
 * (torch.cumsum's order), a = #{a : c[a] <= u c[n-1]} clamped to n - 1 (torch.searchsorted(c,
 * u c[n-1], right=True); c is non-decreasing). c: n doubles of scratch. */
QL_MULTIVERSION
static int64_t ql_draw_exact(const float *row, int64_t n, double md, double T, double u, double *c) {
    for (int64_t a = 0; a < n; ++a) c[a] = ((double)row[a] - md) / T;
    double cum = 0.0;
    for (int64_t a = 0; a < n; ++a) {
        const double x = c[a];
        cum += x < QL_EXP_MIN ? exp(x) : ql_exp_core(x);
        c[a] = cum;
    }
    const double xu = u * c[n - 1];
    int64_t below = 0;
    for (int64_t a = 0; a < n; ++a) below += c[a] <= xu;
    return below < n - 1 ? below : n - 1;
}

/*
 * The reference's draw, from the approximate weights w~ and their block sums: find the block,
 * then the action, by partial sums. The exact weights w are <= 1 and their total S >= 1 (the
 * row's max has weight exp(0) = 1); |w~ - w| <= rho w + alpha (QL_APPROX_REL, QL_APPROX_ABS).
 * Any order of summing m <= n non-negative terms is within (m - 1) eps of their sum (eps = 2^-53),
 * so each partial sum c~[a] here is within rho S + n alpha + 2 n eps S of the reference's c[a],
 * and u c~[n-1] within that + 2 eps S of its u c[n-1]. If the sampled point lies more than
 * g = 2 (2 rho total + 2 n alpha + (4 n + 4) eps total) (twice the sum of both bounds) inside
 * (c~[a-1], c~[a]), the reference picks a too; else ql_draw_exact decides. That happens with
 * probability <= 2 g (n + 1) / total ~ 8 (n + 1) (rho + n alpha / total): <= 3e-3 at n = 50, and
 * it costs one exact row (~250 ns) when it does.
 *
 *   weights   | w0 .. w7   | w8 .. w15       | ... | w48 w49 |
 *   P         |   P0       |   P1            | ... | P6      |   P6 = total
 *   u total   ----------------------^   j = #{P_i <= u total} = 1,
 *                                       then a = 8 + #{P0 + w8 + .. + w_a <= u total}
 */
static inline int64_t ql_draw(const double *w, const double *P, int64_t n, double u, const float *row,
                              double md, double T, double *c) {
    const int64_t nb = (n + QL_BLOCK - 1) / QL_BLOCK;
    const double total = P[nb - 1];
    const double xu = u * total;
    /* counted, not searched with branches (where a search stops is as random as u) */
    int64_t j = 0;
    for (int64_t i = 0; i < nb - 1; ++i) j += P[i] <= xu;
    const double base = j > 0 ? P[j - 1] : 0.0;
    const int64_t a0 = j * QL_BLOCK, m = (a0 + QL_BLOCK < n ? a0 + QL_BLOCK : n) - a0;
    double cs[QL_BLOCK + 1]; /* cs[i]: the CDF before weight a0 + i */
    cs[0] = base;
    int64_t i = 0;
    for (int64_t e = 0; e < m; ++e) {
        cs[e + 1] = cs[e] + w[a0 + e];
        i += e < m - 1 && cs[e + 1] <= xu;
    }
    const double lo = cs[i], hi = cs[i + 1];
    const double g = 2.0 * ((2.0 * QL_APPROX_REL + (double)(4 * n + 4) * 0x1p-53) * total + 2.0 * (double)n * QL_APPROX_ABS);
    if (xu - lo > g && hi - xu > g) return a0 + i;
    return ql_draw_exact(row, n, md, T, u, c);
}

static float ql_row_max(const float *row, int64_t n) {
    float m = row[0];
    for (int64_t a = 1; a < n; ++a)
        if (row[a] > m) m = row[a];
    return m;
}

static void ql_experiment(const ql_block *A, int64_t b, ql_scratch *S) {
    const int64_t n = A->n, K = A->K, steps = A->steps, nsec = A->num_sectors, rows = nsec * n;
    const int64_t nb = (n + QL_BLOCK - 1) / QL_BLOCK;
    float *Qb = A->Q + b * rows * n;
    const float *Db = A->delta + b * n * n * 3;
    const uint8_t *Sb = A->stuck + b * n * n;
    const uint8_t *Fb = A->fallen + b * n * n;
    int64_t *Cb = A->counts + b * rows * n;
    int64_t *Bb = A->bearings + b * 3;
    /* kept here and added at the end: experiments' counters share cache lines (3 int64 each), and
     * adding to them every step made two threads 1.5x, not 2x, as fast as one */
    int64_t bear[3] = {0, 0, 0};
    const double alpha = A->alpha, gamma = A->gamma, head = A->head_offset_m, unit_m = A->unit_m;
    const double reach = A->reach_radius, penalty = A->stuck_penalty;
    const double ahead_coef = A->ahead_coef, progress_coef = A->progress_coef;
    const double approach_coef = A->side_approach_coef, recede_coef = A->side_recede_coef;
    const int adjusted = A->reward_kind == QL_REWARD_ADJUSTED;
    ql_bins bins;
    bins.inner = A->ahead_bin_deg;
    bins.outer = A->side_bin_deg;
    bins.ci = cos(bins.inner / QL_180_PI);
    bins.si = sin(bins.inner / QL_180_PI);
    bins.co = cos(bins.outer / QL_180_PI);
    bins.so = sin(bins.outer / QL_180_PI);

    for (int64_t i = 0; i < rows; ++i) {
        S->rowmax[i] = ql_row_max(Qb + i * n, n);
        S->stamp[i] = -1;
        S->dirty[i] = -1;
    }

    for (int64_t k = 0; k < K; ++k) {
        const double *tg = A->targets + (A->side[b * K + k] > 0 ? 1 : 0) * (steps + 1) * 2;
        const double *ub = A->u + (b * K + k) * steps;
        const double T = A->temps[k], inv_t = 1.0 / T;
        int64_t s = A->start[b];
        double x = 0.0, y = 0.0, yaw = 0.0;
        double c = cos(yaw), sn = sin(yaw);
        double d_prev;
        int64_t xs; /* the state's row: sector of the bearing observed before the action, posture s */
        {
            const double tx = tg[0] - (x + head * c), ty = tg[1] - (y + head * sn);
            const double norm = sqrt(tx * tx + ty * ty);
            d_prev = norm / unit_m;
            xs = ql_sector(ql_classify(tx, ty, yaw, c, sn, norm, &bins), nsec) * n + s;
        }
        const double d0 = d_prev;
        double ret = 0.0;
        int64_t len = 0;
        int terminated = 0;

        for (int64_t t = 0; t < steps; ++t) {
            /* Boltzmann over Q[s, :] / T by inverse CDF, from the row's kept weights */
            const float *row = Qb + xs * n;
            double *ws = S->w + xs * n, *bs = S->bsum + xs * nb, *Ps = S->P + xs * nb;
            if (S->stamp[xs] != k) {
                ql_fill_row(row, n, (double)S->rowmax[xs], inv_t, ws, bs, Ps);
                S->stamp[xs] = k;
                S->dirty[xs] = -1;
            } else if (S->dirty[xs] >= 0) {
                ql_redo_entry(S, xs, row, n, nb, inv_t);
            }
            const int64_t a = ql_draw(ws, Ps, n, ub[t], row, (double)S->rowmax[xs], T, S->c);

            /* envs.task.task_step: envs.frames.compose, then observe */
            const int64_t sa = s * n + a;   /* transition tables: postures only */
            const int64_t xa = xs * n + a;  /* Q-table: the state's row */
            const double dx = (double)Db[sa * 3 + 0];
            const double dy = (double)Db[sa * 3 + 1];
            const double dyaw = (double)Db[sa * 3 + 2];
            const double nx = x + c * dx - sn * dy;
            const double ny = y + sn * dx + c * dy;
            const double nyaw = ql_wrap(yaw + dyaw);
            const double nc = cos(nyaw), ns = sin(nyaw);
            const double *tgt = tg + (t + 1) * 2;
            const double tx = tgt[0] - (nx + head * nc);
            const double ty = tgt[1] - (ny + head * ns);
            const double norm = sqrt(tx * tx + ty * ty);
            const double d = norm / unit_m;
            const ql_class cls = ql_classify(tx, ty, nyaw, nc, ns, norm, &bins);

            /* envs.task rewards */
            const double gain = d_prev - d;
            double r;
            if (Sb[sa]) {
                r = penalty;
            } else if (!adjusted) {
                r = progress_coef * gain;
            } else if (cls.bin == QL_AHEAD) {
                r = ahead_coef * gain;
            } else if (cls.bin == QL_SIDE) {
                r = gain >= 0.0 ? approach_coef * gain : recede_coef * gain;
            } else {
                r = penalty;
            }
            /* envs.task.is_terminated */
            const int term = (d <= reach) || (Fb[sa] != 0);

            /* one-step Q-learning; the next state's sector is the bearing observed after the step */
            const int64_t xn = ql_sector(cls, nsec) * n + a;
            const double boot = term ? 0.0 : (double)S->rowmax[xn];
            const float q_old = Qb[xa];
            const double q = (double)q_old;
            const float q_new = (float)(q + alpha * (r + gamma * boot - q));
            Qb[xa] = q_new;
            if (q_new != q_old) {
                const float m = S->rowmax[xs];
                if (q_new > m) {
                    S->rowmax[xs] = q_new;
                    S->stamp[xs] = -1;
                } else if (q_old == m) {
                    const float m2 = ql_row_max(row, n);
                    S->rowmax[xs] = m2;
                    if (m2 != m) S->stamp[xs] = -1;
                }
                if (S->stamp[xs] == k) { /* the weight is redone at the row's next draw (ql_redo_entry) */
                    if (S->dirty[xs] >= 0 && S->dirty[xs] != a) ql_redo_entry(S, xs, row, n, nb, inv_t);
                    S->dirty[xs] = a;
                }
            }

            Cb[xa] += 1;
            bear[cls.bin == QL_AHEAD ? 1 : (cls.left ? 0 : 2)] += 1;
            ret += r;
            len += 1;
            s = a;
            xs = xn;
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
    for (int i = 0; i < 3; ++i) Bb[i] += bear[i];
}

static void *ql_worker(void *p) {
    ql_work *W = (ql_work *)p;
    const ql_block *A = W->A;
    const size_t n = (size_t)(A->n > 0 ? A->n : 1);
    const size_t rows = (size_t)A->num_sectors * n; /* states: (sector, posture) */
    const size_t nb = (n + QL_BLOCK - 1) / QL_BLOCK;
    ql_scratch S;
    S.w = (double *)malloc(sizeof(double) * rows * n);
    S.bsum = (double *)malloc(sizeof(double) * rows * nb);
    S.P = (double *)malloc(sizeof(double) * rows * nb);
    S.c = (double *)malloc(sizeof(double) * n);
    S.rowmax = (float *)malloc(sizeof(float) * rows);
    S.stamp = (int64_t *)malloc(sizeof(int64_t) * rows);
    S.dirty = (int64_t *)malloc(sizeof(int64_t) * rows);
    if (S.w && S.bsum && S.P && S.c && S.rowmax && S.stamp && S.dirty) {
        for (;;) {
            int64_t b = __atomic_fetch_add(&W->next, 1, __ATOMIC_RELAXED);
            if (b >= A->B) break;
            ql_experiment(A, b, &S);
        }
    } else {
        __atomic_store_n(&W->failed, 1, __ATOMIC_SEQ_CST);
    }
    free(S.w);
    free(S.c);
    free(S.rowmax);
    free(S.stamp);
    free(S.dirty);
    free(S.bsum);
    free(S.P);
    return NULL;
}

/* Returns 0 on success, -1 if scratch memory could not be allocated, -2 for bad arguments. */
int qdsega_qlearn_block(const ql_block *A) {
    if (A->num_sectors != 1 && A->num_sectors != 3 && A->num_sectors != 5) return -2; /* envs.task.SECTOR_COUNTS */
    if (A->reward_kind != QL_REWARD_PROGRESS && A->reward_kind != QL_REWARD_ADJUSTED) return -2;
    pthread_once(&ql_exp_once, ql_exp_init);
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

/*
 * Test hooks (tests/test_qlearning_draw.py): the draw's parts on one row, as ql_experiment
 * uses them. vector: 1 = the AVX2 path (returns -1 if this CPU or build has none), 0 = scalar.
 */
int qdsega_qlearn_test_fill(const float *row, int64_t n, double md, double T, int vector, double *w, double *P) {
    pthread_once(&ql_exp_once, ql_exp_init);
    if (vector) {
#ifdef QL_HAVE_AVX2_PATH
        if (ql_weights != ql_weights_avx2) return -1;
        ql_weights_avx2(row, n, md, 1.0 / T, w);
#else
        return -1;
#endif
    } else {
        ql_weights_scalar(row, n, md, 1.0 / T, w);
    }
    double *bsum = (double *)malloc(sizeof(double) * (size_t)((n + QL_BLOCK - 1) / QL_BLOCK));
    if (!bsum) return -2;
    ql_prefix_row(w, n, bsum, P);
    free(bsum);
    return 0;
}

/* The action drawn for uniform u: exact = 1, the reference's formula (ql_draw_exact); 0, through the
 * approximate weights (ql_draw; *fell_back = 1 if it had to defer to the exact draw). */
int64_t qdsega_qlearn_test_draw(const float *row, int64_t n, double md, double T, double u, int exact,
                                int *fell_back) {
    pthread_once(&ql_exp_once, ql_exp_init);
    const size_t nb = (size_t)((n + QL_BLOCK - 1) / QL_BLOCK);
    double *w = (double *)malloc(sizeof(double) * ((size_t)n * 2 + 2 * nb));
    if (!w) return -1;
    double *c = w + n, *bsum = w + 2 * n, *P = bsum + nb;
    int64_t a;
    if (exact) {
        a = ql_draw_exact(row, n, md, T, u, c);
        *fell_back = 0;
    } else {
        ql_fill_row(row, n, md, 1.0 / T, w, bsum, P);
        c[0] = -1.0; /* ql_draw_exact writes c[0] >= 0 when it runs */
        a = ql_draw(w, P, n, u, row, md, T, c);
        *fell_back = c[0] >= 0.0;
    }
    free(w);
    return a;
}

/* The bounds the draw assumes: |w~ - w| <= rel w + abs. */
double qdsega_qlearn_test_approx_rel(void) { return QL_APPROX_REL; }
double qdsega_qlearn_test_approx_abs(void) { return QL_APPROX_ABS; }

/* Lets the loader check that it got the library it expects. */
int qdsega_qlearn_abi_version(void) { return 3; }

/* sizeof(ql_block), checked against ctypes.sizeof(QLBlock) by the loader. */
int64_t qdsega_qlearn_block_size(void) { return (int64_t)sizeof(ql_block); }
