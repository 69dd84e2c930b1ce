/* The default solver's fast path (solver_default._FastPlan.solve) in C, for the live tick.
 *
 * The same arithmetic as the numpy code, one frame of every avatar of a plan per call: the
 * plan's constants are built in Python (see _FastPlan) and handed over as a ZZPlan; the
 * caller checks that every joint used is seen. Returns 0 with out and trans written, or a
 * positive code (nothing written that the caller keeps) when the frame needs the general
 * code. Quaternions are (w, x, y, z), Hamilton products. No allocation, no globals.
 */

#include <math.h>
#include <stdint.h>
#include <string.h>

#if defined(_WIN32)
#define ZZ_EXPORT __declspec(dllexport)
#else
#define ZZ_EXPORT __attribute__((visibility("default")))
#endif

#define ZZ_ABI 2

typedef struct {
    int64_t abi;                /* ZZ_ABI */
    int64_t count;              /* avatars (solvers) */
    int64_t total;              /* their joints, stacked */
    int64_t nb;                 /* bones solved */
    int64_t nh;                 /* bones held */
    int64_t rows;               /* input position rows */
    int64_t n_out;              /* output rows (4 * total + 2 * count) */
    int64_t no_flip;            /* 1: no bone has the flip guard */
    double steady;              /* swings all above this (|.| of the transport): no guard; < 0: none */
    double half_guard;          /* FLIP_GUARD / 2 */
    int64_t g_nnz;              /* Horn's matrices from the flat positions, as (row, column, value) */
    const int64_t *g_row;       /*   row of the flat positions (3 rows) */
    const int64_t *g_col;       /*   entry of the stacked matrices (16 count) */
    const double *g_val;
    int64_t d_nnz;              /* the segments from the positions, likewise */
    const int64_t *d_row;       /*   bone (nb) */
    const int64_t *d_col;       /*   position row (rows) */
    const double *d_val;
    const double *dirs;         /* (nb, 3): rest directions */
    const double *hmts;         /* (nb): half the twist step allowed */
    const uint8_t *flip;        /* (nb): 1 where the flip guard applies */
    const int64_t *bones;       /* (nb): rows of the previous worlds and locals */
    const int64_t *ipr;         /* (nb): reference rows of [transported, bodies, previous worlds] */
    const int64_t *ip;          /* (nb): parent rows of [new worlds, bodies, identity, held worlds] */
    const int64_t *held_state;  /* (nh): rows of the previous locals kept by the held bones */
    const int64_t *held_order;  /* (nh): held bones, parents' levels first */
    const int64_t *held_parent; /* (nh): their parents' rows of the worlds, in that order */
    const int64_t *iout;        /* (n_out): rows of [worlds, solved locals, held locals] */
    const int64_t *root_rows;   /* (2 count): input row of each root (twice) */
    const double *rest_root;    /* (2 count, 3) */
    double *work;               /* zz_work_size(nb, nh, count) doubles of scratch */
} ZZPlan;

ZZ_EXPORT int64_t zz_abi(void) { return ZZ_ABI; }

ZZ_EXPORT int64_t zz_work_size(int64_t nb, int64_t nh, int64_t count)
{
    return 4 * (4 * nb + count + 1 + 2 * nh) + 5 * nb + 16 * count;
}

static void qmul(const double *a, const double *b, double *o)
{
    double w = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
    double x = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
    double y = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
    double z = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
    o[0] = w; o[1] = x; o[2] = y; o[3] = z;
}

static double dot4(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
}

/* Symmetric 4x4 eigen-decomposition by cyclic Jacobi rotations: vals ascending, vecs[:, k]
 * the unit eigenvector of vals[k] (column-major in v: v[4 * k + i] is component i). */
static void eigh4(const double *m, double *vals, double *vecs)
{
    double a[4][4], v[4][4];
    int i, j, k, sweep;
    for (i = 0; i < 4; i++)
        for (j = 0; j < 4; j++) {
            a[i][j] = 0.5 * (m[4 * i + j] + m[4 * j + i]);
            v[i][j] = i == j;
        }
    for (sweep = 0; sweep < 64; sweep++) {
        double off = 0.0;
        for (i = 0; i < 4; i++)
            for (j = i + 1; j < 4; j++)
                off += fabs(a[i][j]);
        if (off == 0.0)
            break;
        for (i = 0; i < 3; i++)
            for (j = i + 1; j < 4; j++) {
                double apq = a[i][j], theta, t, c, s, tau, small = 100.0 * fabs(apq);
                if (apq == 0.0)
                    continue;
                if (sweep > 3 && fabs(a[i][i]) + small == fabs(a[i][i])
                    && fabs(a[j][j]) + small == fabs(a[j][j])) {
                    a[i][j] = a[j][i] = 0.0;      /* below rounding of both diagonals */
                    continue;
                }
                theta = (a[j][j] - a[i][i]) / (2.0 * apq);
                t = fabs(theta) > 1e150 ? 0.5 / theta   /* theta squared would overflow */
                    : (theta >= 0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1.0));
                c = 1.0 / sqrt(t * t + 1.0);
                s = t * c;
                tau = s / (1.0 + c);
                a[i][i] -= t * apq;
                a[j][j] += t * apq;
                a[i][j] = a[j][i] = 0.0;
                for (k = 0; k < 4; k++) {
                    double x, y;
                    if (k != i && k != j) {
                        x = a[k][i];
                        y = a[k][j];
                        a[k][i] = a[i][k] = x - s * (y + tau * x);
                        a[k][j] = a[j][k] = y + s * (x - tau * y);
                    }
                    x = v[k][i];
                    y = v[k][j];
                    v[k][i] = x - s * (y + tau * x);
                    v[k][j] = y + s * (x - tau * y);
                }
            }
    }
    {
        int order[4] = {0, 1, 2, 3};
        for (i = 1; i < 4; i++)                       /* insertion sort, ascending */
            for (j = i; j > 0 && a[order[j]][order[j]] < a[order[j - 1]][order[j - 1]]; j--) {
                int t = order[j]; order[j] = order[j - 1]; order[j - 1] = t;
            }
        for (k = 0; k < 4; k++) {
            double n = 0.0;
            vals[k] = a[order[k]][order[k]];
            for (i = 0; i < 4; i++)
                n += v[i][order[k]] * v[i][order[k]];
            n = 1.0 / sqrt(n);
            for (i = 0; i < 4; i++)
                vecs[4 * k + i] = v[i][order[k]] * n;
        }
    }
}

ZZ_EXPORT int zz_plan_solve(const ZZPlan *p, const double *positions, const double *world_prev,
                            const double *local_prev, const double *body_prev,
                            double *out, double *trans)
{
    const int64_t nb = p->nb, nh = p->nh, count = p->count;
    const int64_t width = nb + count + 1 + nh;        /* [new worlds, bodies, identity, held worlds] */
    double *w_tr = p->work;                          /* (nb, 4) transported, then the new worlds */
    double *w_d = w_tr + 4 * nb;                     /* (nb, 4) w_tr * d */
    double *worlds = w_d + 4 * nb;                   /* (width, 4) */
    double *lb = worlds + 4 * width;                 /* (nb, 4) solved locals, then held locals */
    double *lh = lb + 4 * nb;                        /* (nh, 4) */
    double *half = lh + 4 * nh;                      /* (nb) */
    double *sn = half + nb;                          /* (nb) */
    double *seg = sn + nb;                           /* (nb, 3) */
    double *horn = seg + 3 * nb;                     /* (count, 16) */
    double sn_min = INFINITY;
    int64_t a, i, k;

    if (p->abi != ZZ_ABI)
        return 9;
    /* Horn's matrices and the segments: (sparse) linear in the positions. */
    for (k = 0; k < 16 * count; k++)
        horn[k] = 0.0;
    for (k = 0; k < p->g_nnz; k++)
        horn[p->g_col[k]] += positions[p->g_row[k]] * p->g_val[k];
    for (k = 0; k < 3 * nb; k++)
        seg[k] = 0.0;
    for (k = 0; k < p->d_nnz; k++) {
        const double *x = positions + 3 * p->d_col[k], v = p->d_val[k];
        double *o = seg + 3 * p->d_row[k];
        o[0] += v * x[0];
        o[1] += v * x[1];
        o[2] += v * x[2];
    }
    /* The body frames: the top eigenvector, towards the previous body. */
    for (a = 0; a < count; a++) {
        double vals[4], vecs[16], *q = worlds + 4 * (nb + a), d;
        const double *pb = body_prev + 4 * a;
        eigh4(horn + 16 * a, vals, vecs);
        if (!(vals[3] - vals[2] > 1e-9 * fmax(fmax(fabs(vals[0]), fabs(vals[3])), 1e-300)))
            return 1;
        memcpy(q, vecs + 12, 4 * sizeof(double));
        d = dot4(q, pb);
        if (d < 0 || (d == 0 && q[0] < 0))
            for (k = 0; k < 4; k++)
                q[k] = -q[k];
    }
    /* The transported rotations swing * prev = (prev - b prev d) / |.| */
    for (i = 0; i < nb; i++) {
        const double *s = seg + 3 * i, *prev = world_prev + 4 * p->bones[i], *dir = p->dirs + 3 * i;
        double len = sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]), b[4], dq[4], pd[4], bpd[4], nrm;
        if (!(len > 1e-9))
            return 2;
        b[0] = 0.0; b[1] = s[0] / len; b[2] = s[1] / len; b[3] = s[2] / len;
        dq[0] = 0.0; dq[1] = dir[0]; dq[2] = dir[1]; dq[3] = dir[2];
        qmul(prev, dq, pd);
        qmul(b, pd, bpd);
        for (k = 0; k < 4; k++)
            w_tr[4 * i + k] = prev[k] - bpd[k];
        nrm = sqrt(dot4(w_tr + 4 * i, w_tr + 4 * i));
        sn[i] = nrm;
        if (nrm < sn_min)
            sn_min = nrm;
    }
    if (!(sn_min > 1.4142135623730951e-6))             /* 1 + a.b > 1e-12 */
        return 3;
    for (i = 0; i < nb; i++) {
        double dq[4], *w = w_tr + 4 * i;
        const double *dir = p->dirs + 3 * i;
        for (k = 0; k < 4; k++)
            w[k] /= sn[i];
        dq[0] = 0.0; dq[1] = dir[0]; dq[2] = dir[1]; dq[3] = dir[2];
        qmul(w, dq, w_d + 4 * i);
    }
    /* The twist read off the transported local, limited; then the new worlds. */
    for (i = 0; i < nb; i++) {
        int64_t j = p->ipr[i];
        const double *ref = j < nb ? w_tr + 4 * j
                          : j < nb + count ? worlds + 4 * j
                          : world_prev + 4 * (j - nb - count);
        double lw = dot4(w_tr + 4 * i, ref), lt = dot4(w_d + 4 * i, ref), hl;
        if (!(lw * lw + lt * lt > 5e-13))               /* folded straight back */
            return 4;
        half[i] = atan2(lt * lw, lw * lw);
        hl = p->hmts[i];
        if (!(p->no_flip || (p->steady >= 0 && sn_min > p->steady)) && p->flip[i]) {
            double g = p->half_guard - acos(fmin(0.5 * sn[i], 1.0));
            hl = fmin(hl, fmax(g, 0.0));
        }
        half[i] = fmin(fmax(half[i], -hl), hl);
    }
    for (i = 0; i < nb; i++) {
        double c = cos(half[i]), s = sin(half[i]);
        for (k = 0; k < 4; k++)
            worlds[4 * i + k] = c * w_tr[4 * i + k] + s * w_d[4 * i + k];
    }
    /* identity, then the held bones: their kept local under their parent's new world */
    {
        double *id = worlds + 4 * (nb + count);
        id[0] = 1.0; id[1] = id[2] = id[3] = 0.0;
    }
    for (k = 0; k < nh; k++)
        memcpy(lh + 4 * k, local_prev + 4 * p->held_state[k], 4 * sizeof(double));
    for (k = 0; k < nh; k++) {
        int64_t h = p->held_order[k];
        qmul(worlds + 4 * p->held_parent[k], lh + 4 * h, worlds + 4 * (nb + count + 1 + h));
    }
    /* the solved bones' locals, sign-aligned with the previous frame's */
    for (i = 0; i < nb; i++) {
        const double *par = worlds + 4 * p->ip[i];
        double c[4] = {par[0], -par[1], -par[2], -par[3]}, *l = lb + 4 * i;
        qmul(c, worlds + 4 * i, l);
        if (dot4(l, local_prev + 4 * p->bones[i]) < 0)
            for (k = 0; k < 4; k++)
                l[k] = -l[k];
    }
    /* one gather from [worlds, solved locals, held locals] (contiguous: lh follows lb) */
    for (i = 0; i < p->n_out; i++) {
        int64_t j = p->iout[i];
        memcpy(out + 4 * i, j < width ? worlds + 4 * j : lb + 4 * (j - width), 4 * sizeof(double));
    }
    for (a = 0; a < 2 * count; a++)
        for (k = 0; k < 3; k++)
            trans[3 * a + k] = positions[3 * p->root_rows[a] + k] - p->rest_root[3 * a + k];
    return 0;
}

/* One Euro on joint positions when every joint is seen now and was before
 * (one_euro.OneEuroPositions._filter_all): x, prev (n, 3), dx_prev (n) in; out and out_copy
 * (n, 3), dx (n) written. Returns 1, writing nothing, when a joint is not tracked (state 0)
 * or not finite: the caller's general code handles that frame. */
ZZ_EXPORT int zz_euro_positions(int64_t n, const double *x, const int8_t *states, const double *prev,
                                const double *dx_prev, double dt, double min_cutoff, double beta,
                                double d_cutoff, double inferred_scale,
                                double *out, double *out_copy, double *dx)
{
    const double two_pi = 6.283185307179586;
    double rd = two_pi * d_cutoff * dt, ad = rd / (rd + 1.0), k = two_pi * dt;
    int64_t i, c;
    for (i = 0; i < n; i++)
        if (states[i] <= 0 || !isfinite(x[3 * i]) || !isfinite(x[3 * i + 1]) || !isfinite(x[3 * i + 2]))
            return 1;
    for (i = 0; i < n; i++) {
        double d[3], len, r, a;
        for (c = 0; c < 3; c++)
            d[c] = x[3 * i + c] - prev[3 * i + c];
        len = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        dx[i] = len * (ad / dt) + (1.0 - ad) * dx_prev[i];
        r = dx[i] * (k * beta) + k * min_cutoff;
        if (states[i] == 1)
            r *= inferred_scale;
        a = r / (r + 1.0);
        for (c = 0; c < 3; c++)
            out[3 * i + c] = out_copy[3 * i + c] = d[c] * a + prev[3 * i + c];
    }
    return 0;
}
