/*
 * QDSEGA tabular Q-learning on measured transition tables: one block of trials for B
 * independent experiments, parallel over experiments (pthreads).
 *
 * This is the fast path of qdsega_torch.learning.qlearning.learn(); the reference path
 * (qlearning_reference.py) is plain torch and calls envs.task.task_step. The arithmetic
 * mirrors the reference's, in the same order and precision (poses, distances, rewards and
 * the Boltzmann weights in double; the Q-table in float32, each update computed in double and
 * rounded once), and consumes the same pre-drawn uniforms. Where it does the work differently
 * for speed, it says so and why the result is the reference's: the draw from approximate weights
 * kept per row, checked against a proven error bound, with the exact draw where the bound cannot
 * decide (ql_draw; the exact weights by ql_exp, envs.util.fpmath's exp), bearing bins without atan2
 * (ql_classify, exact fallback near the edges), per-experiment counters (no cache lines shared
 * between threads), a fill that takes the block sums in the AVX2 registers (ql_weights_sums_avx2),
 * an SSE row max (ql_row_max: the scalar loop wherever the bits could differ: NaN, a zero max) and
 * the reward's bin and sign chosen by bit masks (ql_select), all of them the same values.
 * Speed (issue 25): what envs.util.fpmath cost the fast path was mostly outside this file: a per-trial
 * envs.util.fpmath.exp_scalar for the temperatures (~0.1 ms a trial, now one call a block,
 * QLearningConfig.temperatures). Measured here on a shared 2-core EPYC, one thread, best of 12:
 * this kernel's changes gave ~3 % at the schedule's start and none over the paper's schedule;
 * where the step's time goes (cpu-clock samples): the pose / cos-sin / distance / bin chain ~35 %,
 * the row fills (0.5-0.7 a step: a new T every trial) ~20-25 %, the draw ~15 %.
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
 * qdsega_torch.learning.qlearning_fast.QLBlock (a ctypes.Structure; a test parses this struct and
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

/* cond ? a : b, the bits of a or b chosen by a mask (no branch for the compiler to make). */
static inline double ql_select(int cond, double a, double b) {
    const uint64_t m = (uint64_t)0 - (uint64_t)(cond != 0);
    uint64_t ua, ub;
    memcpy(&ua, &a, sizeof ua);
    memcpy(&ub, &b, sizeof ub);
    const uint64_t r = (ua & m) | (ub & ~m);
    double out;
    memcpy(&out, &r, sizeof out);
    return out;
}

/* envs.frames.wrap_angle */
static inline double ql_wrap(double angle) {
    return ql_remainder(angle + QL_PI, QL_TWO_PI) - QL_PI;
}

static inline double ql_atan2(double y, double x); /* envs.util.fpmath.atan2, below */

/* envs.task.observe_target's bearing (degrees) of the head-to-target vector (tx, ty) seen
 * from yaw: the reference formula, operation by operation. */
static inline double ql_bearing_deg(double tx, double ty, double yaw) {
    double wa = ql_atan2(ty, tx);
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
 * envs.util.fpmath, operation for operation (tests/test_fpmath.py checks the bits): exp for the
 * Boltzmann weights and (cos, sin) for the poses, from +, -, * and exact power-of-two scaling
 * only, so that they are one function on every CPU (libm's and torch's differ in the last bit
 * between machines and between each other). -ffp-contract=off keeps every product rounded.
 *
 * ql_exp: k = round(128 x / ln2), x = k ln2 / 128 + r, exp(x) = 2^floor(k/128) 2^((k mod 128)/128) e^r,
 * 2^(j/128) as hi + lo (the table below, envs.util.fpmath.exp2_table()), e^r - 1 by its degree-5 Taylor
 * polynomial.
 * Within 1 ulp on [-708, 0]; 0 below QL_EXP_MIN.
 */
#define QL_EXP_MIN (-708.0)
#define QL_EXP_N 128
#define QL_SHIFT 0x1.8p52 /* + then - rounds a double of magnitude < 2^51 to an integer */
static const double ql_exp2[QL_EXP_N][2] = { /* envs.util.fpmath.exp2_table() */
    {0x1.0000000000000p+0, 0x0.0p+0},
    {0x1.0163da9fb3335p+0, 0x1.b61299ab8cdb7p-54},
    {0x1.02c9a3e778061p+0, -0x1.19083535b085dp-56},
    {0x1.04315e86e7f85p+0, -0x1.0a31c1977c96ep-54},
    {0x1.059b0d3158574p+0, 0x1.d73e2a475b465p-55},
    {0x1.0706b29ddf6dep+0, -0x1.c91dfe2b13c27p-55},
    {0x1.0874518759bc8p+0, 0x1.186be4bb284ffp-57},
    {0x1.09e3ecac6f383p+0, 0x1.1487818316136p-54},
    {0x1.0b5586cf9890fp+0, 0x1.8a62e4adc610bp-54},
    {0x1.0cc922b7247f7p+0, 0x1.01edc16e24f71p-54},
    {0x1.0e3ec32d3d1a2p+0, 0x1.03a1727c57b53p-59},
    {0x1.0fb66affed31bp+0, -0x1.b9bedc44ebd7bp-57},
    {0x1.11301d0125b51p+0, -0x1.6c51039449b3ap-54},
    {0x1.12abdc06c31ccp+0, -0x1.1b514b36ca5c7p-58},
    {0x1.1429aaea92de0p+0, -0x1.32fbf9af1369ep-54},
    {0x1.15a98c8a58e51p+0, 0x1.2406ab9eeab0ap-55},
    {0x1.172b83c7d517bp+0, -0x1.19041b9d78a76p-55},
    {0x1.18af9388c8deap+0, -0x1.11023d1970f6cp-54},
    {0x1.1a35beb6fcb75p+0, 0x1.e5b4c7b4968e4p-55},
    {0x1.1bbe084045cd4p+0, -0x1.95386352ef607p-54},
    {0x1.1d4873168b9aap+0, 0x1.e016e00a2643cp-54},
    {0x1.1ed5022fcd91dp+0, -0x1.1df98027bb78cp-54},
    {0x1.2063b88628cd6p+0, 0x1.dc775814a8495p-55},
    {0x1.21f49917ddc96p+0, 0x1.2a97e9494a5eep-55},
    {0x1.2387a6e756238p+0, 0x1.9b07eb6c70573p-54},
    {0x1.251ce4fb2a63fp+0, 0x1.ac155bef4f4a4p-55},
    {0x1.26b4565e27cddp+0, 0x1.2bd339940e9d9p-55},
    {0x1.284dfe1f56381p+0, -0x1.a4c3a8c3f0d7ep-54},
    {0x1.29e9df51fdee1p+0, 0x1.612e8afad1255p-55},
    {0x1.2b87fd0dad990p+0, -0x1.10adcd6381aa4p-59},
    {0x1.2d285a6e4030bp+0, 0x1.0024754db41d5p-54},
    {0x1.2ecafa93e2f56p+0, 0x1.1ca0f45d52383p-56},
    {0x1.306fe0a31b715p+0, 0x1.6f46ad23182e4p-55},
    {0x1.32170fc4cd831p+0, 0x1.a9ce78e18047cp-55},
    {0x1.33c08b26416ffp+0, 0x1.32721843659a6p-54},
    {0x1.356c55f929ff1p+0, -0x1.b5cee5c4e4628p-55},
    {0x1.371a7373aa9cbp+0, -0x1.63aeabf42eae2p-54},
    {0x1.38cae6d05d866p+0, -0x1.e958d3c9904bdp-54},
    {0x1.3a7db34e59ff7p+0, -0x1.5e436d661f5e3p-56},
    {0x1.3c32dc313a8e5p+0, -0x1.efff8375d29c3p-54},
    {0x1.3dea64c123422p+0, 0x1.ada0911f09ebcp-55},
    {0x1.3fa4504ac801cp+0, -0x1.7d023f956f9f3p-54},
    {0x1.4160a21f72e2ap+0, -0x1.ef3691c309278p-58},
    {0x1.431f5d950a897p+0, -0x1.1c7dde35f7999p-55},
    {0x1.44e086061892dp+0, 0x1.89b7a04ef80d0p-59},
    {0x1.46a41ed1d0057p+0, 0x1.c944bd1648a76p-54},
    {0x1.486a2b5c13cd0p+0, 0x1.3c1a3b69062f0p-56},
    {0x1.4a32af0d7d3dep+0, 0x1.9cb62f3d1be56p-54},
    {0x1.4bfdad5362a27p+0, 0x1.d4397afec42e2p-56},
    {0x1.4dcb299fddd0dp+0, 0x1.8ecdbbc6a7833p-54},
    {0x1.4f9b2769d2ca7p+0, -0x1.4b309d25957e3p-54},
    {0x1.516daa2cf6642p+0, -0x1.f768569bd93efp-55},
    {0x1.5342b569d4f82p+0, -0x1.07abe1db13cadp-55},
    {0x1.551a4ca5d920fp+0, -0x1.d689cefede59bp-55},
    {0x1.56f4736b527dap+0, 0x1.9bb2c011d93adp-54},
    {0x1.58d12d497c7fdp+0, 0x1.295e15b9a1de8p-55},
    {0x1.5ab07dd485429p+0, 0x1.6324c054647adp-54},
    {0x1.5c9268a5946b7p+0, 0x1.c4b1b816986a2p-60},
    {0x1.5e76f15ad2148p+0, 0x1.ba6f93080e65ep-54},
    {0x1.605e1b976dc09p+0, -0x1.3e2429b56de47p-54},
    {0x1.6247eb03a5585p+0, -0x1.383c17e40b497p-54},
    {0x1.6434634ccc320p+0, -0x1.c483c759d8933p-55},
    {0x1.6623882552225p+0, -0x1.bb60987591c34p-54},
    {0x1.68155d44ca973p+0, 0x1.038ae44f73e65p-57},
    {0x1.6a09e667f3bcdp+0, -0x1.bdd3413b26456p-54},
    {0x1.6c012750bdabfp+0, -0x1.2895667ff0b0dp-56},
    {0x1.6dfb23c651a2fp+0, -0x1.bbe3a683c88abp-57},
    {0x1.6ff7df9519484p+0, -0x1.83c0f25860ef6p-55},
    {0x1.71f75e8ec5f74p+0, -0x1.16e4786887a99p-55},
    {0x1.73f9a48a58174p+0, -0x1.0a8d96c65d53cp-54},
    {0x1.75feb564267c9p+0, -0x1.0245957316dd3p-54},
    {0x1.780694fde5d3fp+0, 0x1.866b80a02162dp-54},
    {0x1.7a11473eb0187p+0, -0x1.41577ee04992fp-55},
    {0x1.7c1ed0130c132p+0, 0x1.f124cd1164dd6p-54},
    {0x1.7e2f336cf4e62p+0, 0x1.05d02ba15797ep-56},
    {0x1.80427543e1a12p+0, -0x1.27c86626d972bp-54},
    {0x1.82589994cce13p+0, -0x1.d4c1dd41532d8p-54},
    {0x1.8471a4623c7adp+0, -0x1.8d684a341cdfbp-55},
    {0x1.868d99b4492edp+0, -0x1.fc6f89bd4f6bap-54},
    {0x1.88ac7d98a6699p+0, 0x1.994c2f37cb53ap-54},
    {0x1.8ace5422aa0dbp+0, 0x1.6e9f156864b27p-54},
    {0x1.8cf3216b5448cp+0, -0x1.0d55e32e9e3aap-56},
    {0x1.8f1ae99157736p+0, 0x1.5cc13a2e3976cp-55},
    {0x1.9145b0b91ffc6p+0, -0x1.dd6792e582524p-54},
    {0x1.93737b0cdc5e5p+0, -0x1.75fc781b57ebcp-57},
    {0x1.95a44cbc8520fp+0, -0x1.64b7c96a5f039p-56},
    {0x1.97d829fde4e50p+0, -0x1.d185b7c1b85d1p-54},
    {0x1.9a0f170ca07bap+0, -0x1.173bd91cee632p-54},
    {0x1.9c49182a3f090p+0, 0x1.c7c46b071f2bep-56},
    {0x1.9e86319e32323p+0, 0x1.824ca78e64c6ep-56},
    {0x1.a0c667b5de565p+0, -0x1.359495d1cd533p-54},
    {0x1.a309bec4a2d33p+0, 0x1.6305c7ddc36abp-54},
    {0x1.a5503b23e255dp+0, -0x1.d2f6edb8d41e1p-54},
    {0x1.a799e1330b358p+0, 0x1.bcb7ecac563c7p-54},
    {0x1.a9e6b5579fdbfp+0, 0x1.0fac90ef7fd31p-54},
    {0x1.ac36bbfd3f37ap+0, -0x1.f9234cae76cd0p-55},
    {0x1.ae89f995ad3adp+0, 0x1.7a1cd345dcc81p-54},
    {0x1.b0e07298db666p+0, -0x1.bdef54c80e425p-54},
    {0x1.b33a2b84f15fbp+0, -0x1.2805e3084d708p-57},
    {0x1.b59728de5593ap+0, -0x1.c71dfbbba6de3p-54},
    {0x1.b7f76f2fb5e47p+0, -0x1.5584f7e54ac3bp-56},
    {0x1.ba5b030a1064ap+0, -0x1.efcd30e54292ep-54},
    {0x1.bcc1e904bc1d2p+0, 0x1.23dd07a2d9e84p-55},
    {0x1.bf2c25bd71e09p+0, -0x1.efdca3f6b9c73p-54},
    {0x1.c199bdd85529cp+0, 0x1.11065895048ddp-55},
    {0x1.c40ab5fffd07ap+0, 0x1.b4537e083c60ap-54},
    {0x1.c67f12e57d14bp+0, 0x1.2884dff483cadp-54},
    {0x1.c8f6d9406e7b5p+0, 0x1.1acbc48805c44p-56},
    {0x1.cb720dcef9069p+0, 0x1.503cbd1e949dbp-56},
    {0x1.cdf0b555dc3fap+0, -0x1.dd83b53829d72p-55},
    {0x1.d072d4a07897cp+0, -0x1.cbc3743797a9cp-54},
    {0x1.d2f87080d89f2p+0, -0x1.d487b719d8578p-54},
    {0x1.d5818dcfba487p+0, 0x1.2ed02d75b3707p-55},
    {0x1.d80e316c98398p+0, -0x1.11ec18beddfe8p-54},
    {0x1.da9e603db3285p+0, 0x1.c2300696db532p-54},
    {0x1.dd321f301b460p+0, 0x1.2da5778f018c3p-54},
    {0x1.dfc97337b9b5fp+0, -0x1.1a5cd4f184b5cp-54},
    {0x1.e264614f5a129p+0, -0x1.7b627817a1496p-54},
    {0x1.e502ee78b3ff6p+0, 0x1.39e8980a9cc8fp-55},
    {0x1.e7a51fbc74c83p+0, 0x1.2d522ca0c8de2p-54},
    {0x1.ea4afa2a490dap+0, -0x1.e9c23179c2893p-54},
    {0x1.ecf482d8e67f1p+0, -0x1.c93f3b411ad8cp-54},
    {0x1.efa1bee615a27p+0, 0x1.dc7f486a4b6b0p-54},
    {0x1.f252b376bba97p+0, 0x1.3a1a5bf0d8e43p-54},
    {0x1.f50765b6e4540p+0, 0x1.9d3e12dd8a18bp-54},
    {0x1.f7bfdad9cbe14p+0, -0x1.dbb12d006350ap-54},
    {0x1.fa7c1819e90d8p+0, 0x1.74853f3a5931ep-55},
    {0x1.fd3c22b8f71f1p+0, 0x1.2eb74966579e7p-57},
};

static inline double ql_exp(double x) {
    if (x < QL_EXP_MIN) return 0.0;
    const double kd = (x * 0x1.71547652b82fep+7 + QL_SHIFT) - QL_SHIFT; /* x 128 / ln2, rounded */
    const double r = (x - kd * 0x1.62e42fefa0000p-8) - kd * 0x1.cf79abc9e3b3ap-47; /* hi: k hi exact */
    const int64_t k = (int64_t)kd;
    const int64_t j = k & (QL_EXP_N - 1);
    const double r2 = r * r;
    const double q = r + r2 * (0.5 + r * (1.0 / 6 + r * (1.0 / 24 + r * (1.0 / 120)))); /* e^r - 1 */
    const int64_t scale_bits = ((k >> 7) + 1023) << 52; /* arithmetic shift: floor(k / 128) */
    double scale;
    memcpy(&scale, &scale_bits, sizeof scale);
    const double th = ql_exp2[j][0];
    return (th + (th * q + ql_exp2[j][1])) * scale;
}

/* ql_cos_sin: x = k pi/2 + r (pi/2 as a 33-bit hi, exact times k for |k| < 2^20, + lo), fdlibm's
 * __kernel_sin / __kernel_cos polynomials on |r| <= pi/4, the quadrant k mod 4. Within 1 ulp for
 * |x| <= 2 pi (measured); the poses' yaw is wrapped to [-pi, pi). */
static inline void ql_cos_sin(double x, double *c, double *s) {
    const double kd = (x * 6.36619772367581382433e-01 + QL_SHIFT) - QL_SHIFT;
    const double r = (x - kd * 1.57079632673412561417e+00) - kd * 6.07710050650619224932e-11;
    const double z = r * r;
    const double ks = r + (z * r) * (-1.66666666666666324348e-01 + z * (8.33333333332248946124e-03 +
                      z * (-1.98412698298579493134e-04 + z * (2.75573137070700676789e-06 +
                      z * (-2.50507602534068634195e-08 + z * 1.58969099521155010221e-10)))));
    const double kc = 1.0 - (0.5 * z - z * (z * (4.16666666666666019037e-02 + z * (-1.38888888888741095749e-03 +
                      z * (2.48015872894767294178e-05 + z * (-2.75573143513906633035e-07 +
                      z * (2.08757232129817482790e-09 + z * -1.13596475577881948265e-11)))))));
    switch ((isfinite(kd) ? (int64_t)kd : 0) & 3) {
    case 0: *c = kc; *s = ks; break;
    case 1: *c = -ks; *s = kc; break;
    case 2: *c = -kc; *s = -ks; break;
    default: *c = ks; *s = -kc; break;
    }
}

/* ql_atan2: fdlibm's atan2 as envs.util.fpmath.atan2 writes it (finite arguments; within 1 ulp):
 * atan(r) for r = |y / x| after moving r next to 0, 0.5, 1, 1.5 or inf (atan known there as hi +
 * lo), then the quadrant from the signs. */
static const double ql_atan_hi[5] = {0.0, 4.63647609000806093515e-01, 7.85398163397448278999e-01,
                                     9.82793723247329054082e-01, 1.57079632679489655800e+00};
static const double ql_atan_lo[5] = {0.0, 2.26987774529616870924e-17, 3.06161699786838301793e-17,
                                     1.39033110312309984516e-17, 6.12323399573676603587e-17};
#define QL_PI_LO 1.2246467991473531772e-16
#define QL_PI_O_2 1.5707963267948965580e+00

static inline double ql_atan_nonnegative(double r) {
    const int zone = (r >= 0.4375) + (r >= 0.6875) + (r >= 1.1875) + (r >= 2.4375);
    double num, den;
    switch (zone) {
    case 0: num = r; den = 1.0; break;
    case 1: num = 2.0 * r - 1.0; den = 2.0 + r; break;
    case 2: num = r - 1.0; den = r + 1.0; break;
    case 3: num = r - 1.5; den = 1.0 + 1.5 * r; break;
    default: num = -1.0; den = r; break;
    }
    const double x = num / den;
    const double z = x * x, w = z * z;
    const double s1 = z * (3.33333333333329318027e-01 + w * (1.42857142725034663711e-01 + w * (9.09088713343650656196e-02 +
                      w * (6.66107313738753120669e-02 + w * (4.97687799461593236017e-02 + w * 1.62858201153657823623e-02)))));
    const double s2 = w * (-1.99999999998764832476e-01 + w * (-1.11111104054623557880e-01 + w * (-7.69187620504482999495e-02 +
                      w * (-5.83357013379057348645e-02 + w * -3.65315727442169155270e-02))));
    if (zone == 0) return x - x * (s1 + s2);
    return ql_atan_hi[zone] - ((x * (s1 + s2) - ql_atan_lo[zone]) - x);
}

static inline double ql_atan2(double y, double x) {
    const double ay = fabs(y), ax = fabs(x);
    const double ratio = ay / (ax == 0.0 ? 1.0 : ax);
    const int steep = ax == 0.0 || ratio > 0x1p60;
    const int x_negative = signbit(x) != 0;
    const int flat_behind = x_negative && ratio < 0x1p-60;
    double z = ql_atan_nonnegative(steep || flat_behind ? 0.0 : ratio);
    if (steep)
        z = QL_PI_O_2 + 0.5 * QL_PI_LO;
    else if (flat_behind)
        z = 0.0;
    const double behind = x_negative && !steep ? QL_PI - (z - QL_PI_LO) : z;
    if (ay == 0.0) return x_negative ? (signbit(y) ? -QL_PI : QL_PI) : y;
    return signbit(y) ? -behind : behind;
}

static pthread_once_t ql_exp_once = PTHREAD_ONCE_INIT;
static void ql_select_approx(void);
static void ql_exp_init(void) { ql_select_approx(); }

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

/* ql_weights_scalar's contract (weights within the same bounds), eight per vector; with bsum
 * non-null also the row's block sums (a vector is one block of QL_BLOCK = 8 weights: its sum is
 * taken in the registers, ((w0 + w4) + (w2 + w6)) + ((w1 + w5) + (w3 + w7)), another order than
 * ql_sum_block's tree, within the same bound: any order of summing non-negative terms is, see
 * ql_draw) and P. This saves the fill's second pass over w (fills are 0.5-0.7 per step). */
__attribute__((target("avx2,fma")))
static void ql_weights_sums_avx2(const float *row, int64_t n, double md, double inv_t, double *w, double *bsum,
                                 double *P);
__attribute__((target("avx2,fma")))
static void ql_weights_avx2(const float *row, int64_t n, double md, double inv_t, double *w) {
    ql_weights_sums_avx2(row, n, md, inv_t, w, NULL, NULL);
}
__attribute__((target("avx2,fma")))
static void ql_weights_sums_avx2(const float *row, int64_t n, double md, double inv_t, double *w, double *bsum,
                                 double *P) {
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
    int64_t a = 0, j = 0;
    double c = 0.0; /* P[j - 1] */
    for (; a + 8 <= n; a += 8, ++j) {
        const __m256 v = ql_approx8(_mm256_loadu_ps(row + a), &K);
        const __m256d lo = _mm256_cvtps_pd(_mm256_castps256_ps128(v)), hi = _mm256_cvtps_pd(_mm256_extractf128_ps(v, 1));
        _mm256_storeu_pd(w + a, lo);
        _mm256_storeu_pd(w + a + 4, hi);
        if (bsum) {
            const __m256d s4 = _mm256_add_pd(lo, hi);
            const __m128d s2 = _mm_add_pd(_mm256_castpd256_pd128(s4), _mm256_extractf128_pd(s4, 1));
            const double b = _mm_cvtsd_f64(_mm_add_sd(s2, _mm_unpackhi_pd(s2, s2)));
            bsum[j] = b;
            c += b;
            P[j] = c;
        }
    }
    if (a < n) { /* the tail through a padded copy (no read past the row) */
        float q[8];
        double out[8];
        for (int i = 0; i < 8; ++i) q[i] = a + i < n ? row[a + i] : (float)md;
        ql_store8(ql_approx8(_mm256_loadu_ps(q), &K), out);
        for (int64_t i = 0; a + i < n; ++i) w[a + i] = out[i];
        if (bsum) {
            bsum[j] = ql_sum_block(w, a, n);
            P[j] = c + bsum[j];
        }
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
#ifdef QL_HAVE_AVX2_PATH
    if (ql_weights == ql_weights_avx2) {
        ql_weights_sums_avx2(row, n, md, inv_t, w, bsum, P);
        return;
    }
#endif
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
static int64_t ql_draw_exact(const float *row, int64_t n, double md, double T, double u, double *c) {
    for (int64_t a = 0; a < n; ++a) c[a] = ((double)row[a] - md) / T;
    double cum = 0.0;
    for (int64_t a = 0; a < n; ++a) {
        const double x = c[a];
        cum += ql_exp(x);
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

/* The row's max as the reference loop finds it (the first of the largest, NaN if row[0] is one). */
static float ql_row_max_scalar(const float *row, int64_t n) {
    float m = row[0];
    for (int64_t a = 1; a < n; ++a)
        if (row[a] > m) m = row[a];
    return m;
}

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
/* ql_row_max_scalar with SSE (x86-64's baseline: every CPU this builds for), four lanes and two
 * accumulators. A nonzero max of NaN-free floats has one bit pattern, so any order finds the same
 * bits; a row with a NaN, or whose max is +-0 (where the first zero's sign is the scalar loop's
 * answer), goes to the scalar loop. */
static float ql_row_max(const float *row, int64_t n) {
    if (n < 8) return ql_row_max_scalar(row, n);
    __m128 m0 = _mm_loadu_ps(row), m1 = _mm_loadu_ps(row + 4);
    __m128 nan = _mm_or_ps(_mm_cmpunord_ps(m0, m0), _mm_cmpunord_ps(m1, m1));
    int64_t a = 8;
    for (; a + 8 <= n; a += 8) {
        const __m128 v0 = _mm_loadu_ps(row + a), v1 = _mm_loadu_ps(row + a + 4);
        nan = _mm_or_ps(nan, _mm_or_ps(_mm_cmpunord_ps(v0, v0), _mm_cmpunord_ps(v1, v1)));
        m0 = _mm_max_ps(m0, v0);
        m1 = _mm_max_ps(m1, v1);
    }
    if (a + 4 <= n) {
        const __m128 v0 = _mm_loadu_ps(row + a);
        nan = _mm_or_ps(nan, _mm_cmpunord_ps(v0, v0));
        m0 = _mm_max_ps(m0, v0);
        a += 4;
    }
    if (a < n) { /* the last n - a < 4 through the row's last four entries (n >= 8: inside the row) */
        const __m128 v0 = _mm_loadu_ps(row + n - 4);
        nan = _mm_or_ps(nan, _mm_cmpunord_ps(v0, v0));
        m1 = _mm_max_ps(m1, v0);
    }
    __m128 m = _mm_max_ps(m0, m1);
    m = _mm_max_ps(m, _mm_movehl_ps(m, m));
    m = _mm_max_ss(m, _mm_shuffle_ps(m, m, 1));
    const float v = _mm_cvtss_f32(m);
    if (_mm_movemask_ps(nan) != 0 || v == 0.0f) return ql_row_max_scalar(row, n);
    return v;
}
#else
#define ql_row_max ql_row_max_scalar
#endif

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
        double c = 1.0, sn = 0.0; /* ql_cos_sin(0) */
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
            double nc, ns;
            ql_cos_sin(nyaw, &nc, &ns);
            const double *tgt = tg + (t + 1) * 2;
            const double tx = tgt[0] - (nx + head * nc);
            const double ty = tgt[1] - (ny + head * ns);
            const double norm = sqrt(tx * tx + ty * ty);
            const double d = norm / unit_m;
            const ql_class cls = ql_classify(tx, ty, nyaw, nc, ns, norm, &bins);

            /* envs.task rewards */
            const double gain = d_prev - d;
            /* the same products, chosen by bit masks, not branches: the bin and the sign of the gain
             * are as random as the step, and a mispredicted branch here, at the end of the step's
             * longest chain (pose, cos/sin, distance, bin), held back the next step */
            const double r_side = ql_select(gain >= 0.0, approach_coef * gain, recede_coef * gain);
            const double r_adj = ql_select(cls.bin == QL_AHEAD, ahead_coef * gain,
                                           ql_select(cls.bin == QL_SIDE, r_side, penalty));
            const double r = ql_select(Sb[sa] != 0, penalty, adjusted ? r_adj : progress_coef * gain);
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
#else
        return -1;
#endif
    }
    double *bsum = (double *)malloc(sizeof(double) * (size_t)((n + QL_BLOCK - 1) / QL_BLOCK));
    if (!bsum) return -2;
#ifdef QL_HAVE_AVX2_PATH
    if (vector) /* the fused fill ql_experiment runs: weights, block sums and P in one pass */
        ql_weights_sums_avx2(row, n, md, 1.0 / T, w, bsum, P);
    else
#endif
    {
        ql_weights_scalar(row, n, md, 1.0 / T, w);
        ql_prefix_row(w, n, bsum, P);
    }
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

/* Which approximate-weights path the draws use: vector = 0, the scalar one (what a CPU without
 * AVX2 runs); 1, the CPU's best. Returns 1 if the AVX2 path is now in use. The draws are the same
 * either way (tests/test_qlearning.py runs both). */
int qdsega_qlearn_use_vector_path(int vector) {
    pthread_once(&ql_exp_once, ql_exp_init);
    if (vector)
        ql_select_approx();
    else
        ql_weights = ql_weights_scalar;
#ifdef QL_HAVE_AVX2_PATH
    return ql_weights == ql_weights_avx2;
#else
    return 0;
#endif
}

/* The kernel's envs.util.fpmath functions on n values (tests/test_fpmath.py, the self-check). */
void qdsega_qlearn_test_exp(const double *x, int64_t n, double *out) {
    for (int64_t i = 0; i < n; ++i) out[i] = ql_exp(x[i]);
}
void qdsega_qlearn_test_cos_sin(const double *x, int64_t n, double *c, double *s) {
    for (int64_t i = 0; i < n; ++i) ql_cos_sin(x[i], c + i, s + i);
}
void qdsega_qlearn_test_atan2(const double *y, const double *x, int64_t n, double *out) {
    for (int64_t i = 0; i < n; ++i) out[i] = ql_atan2(y[i], x[i]);
}

/* Lets the loader check that it got the library it expects. */
int qdsega_qlearn_abi_version(void) { return 3; }

/* sizeof(ql_block), checked against ctypes.sizeof(QLBlock) by the loader. */
int64_t qdsega_qlearn_block_size(void) { return (int64_t)sizeof(ql_block); }
