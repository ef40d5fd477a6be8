/* The real-time iteration's stage-wise QP (baselines/mpc/ocp_qp.py) solved by a primal-dual
 * interior-point method whose Newton systems are solved by a Riccati recursion, written for the
 * problem's fixed sizes so that the compiler unrolls and vectorises every block operation.
 *
 * The QP, stages k = 0 .. N (the measured node 0 has no state unknown, node N no input):
 *
 *   min  sum_k  1/2 x'Q x + u'S x + 1/2 u'R u + q'x + r'u  +  1/2 Z (sl^2 + su^2) + zl'sl + zu'su
 *   s.t. x_{k+1} = A x_k + B u_k + b_k                    (k < N; x_0 = 0)
 *        lbu <= u_k <= ubu                               (k < N)
 *        lg - sl <= C x_k <= ug + su,  sl, su >= 0        (k >= 1; three rows)
 *
 * which is exactly what hpipm_qp.c hands to HPIPM, read from the same stacked column-major blocks
 * and answered in the same arrays, so the two are interchangeable.
 *
 * Per stage the sixteen inequalities g(y) - t = 0, t >= 0, with multipliers lam >= 0, are
 *   [0, 2) u - lbu,  [2, 4) ubu - u,  [4, 7) C x + sl - lg,  [7, 10) ug - C x + su,
 *   [10, 13) sl,     [13, 16) su.
 * Each Newton step eliminates t and lam (W = lam / t), then the slacks row by row (each appears in
 * one band row and its own bound), leaving an equality-constrained LQ problem in (x, u) whose
 * Riccati recursion is factorised once per iteration and solved twice (Mehrotra's predictor and
 * corrector).  It stops where the stationarity, dynamics and inequality residuals are at most tol
 * (largest absolute value) and every complementarity product t lam at most tol_comp.  Everything
 * is allocated in usv_ric_new.
 */
#include <math.h>
#ifdef USV_RIC_DEBUG
#include <stdio.h>
#endif
#include <stdlib.h>
#include <string.h>

#define NX 8
#define NU 2
#define NG 3
#define NI 16
/* A's nonzeros sit in its leading NA x NA block: the next pose and velocity do not read the
 * previous input, and the previous input's next value is the input (B's last rows).  Checked at
 * every solve (status 4 where a QP breaks it). */
#define NA 6

typedef struct {
    int N, iter_max;
    double tol, tol_comp, mu0;
    /* the iterate */
    double *x, *u, *sl, *su, *pi, *t, *lam;
    /* residuals: stationarity (x, u, sl, su), dynamics, inequalities, complementarity target */
    double *rx, *ru, *rsl, *rsu, *c, *rg, *rc;
    /* the factorisation: P_k, L_k (Cholesky of the reduced input Hessian), V_k = L^-1 Su_k,
     * W = lam / t, the slacks' diagonal hl, hu, the state weight phi of the band rows */
    double *P, *L, *V, *W, *hl, *hu, *phi;
    /* the vector pass: linear terms, p_k, L^-1 (ru + B'pb), and the direction */
    double *gx, *gu, *gsl, *gsu, *p, *kv;
    double *dx, *du, *dsl, *dsu, *dpi, *dt, *dlam;
    double *dt_aff, *dlam_aff;
    void *mem;
} usv_ric;

/* The inequalities stage k has: [lo, hi). */
static inline void range_of(const usv_ric *h, int k, int *lo, int *hi) {
    *lo = (k == h->N) ? 4 : 0;
    *hi = (k == 0) ? 4 : NI;
}

void usv_ric_free(usv_ric *h) {
    if (!h) return;
    free(h->mem);
    free(h);
}

usv_ric *usv_ric_new(int N, int iter_max, double tol, double tol_comp, double mu0) {
    if (N < 1) return NULL;
    usv_ric *h = calloc(1, sizeof(usv_ric));
    if (!h) return NULL;
    h->N = N;
    h->iter_max = iter_max;
    h->tol = tol;
    h->tol_comp = tol_comp;
    h->mu0 = mu0;
    const int S = N + 1;
    /* sizes, in doubles, of every array (per stage) */
    const int sizes[] = {
        NX, NU, NG, NG, NX, NI, NI,        /* x u sl su pi t lam */
        NX, NU, NG, NG, NX, NI, NI,        /* rx ru rsl rsu c rg rc */
        NX * NX, 3, NU * NX, NI, NG, NG, NG, /* P L V W hl hu phi */
        NX, NU, NG, NG, NX, NU,            /* gx gu gsl gsu p kv */
        NX, NU, NG, NG, NX, NI, NI,        /* dx du dsl dsu dpi dt dlam */
        NI, NI,                            /* dt_aff dlam_aff */
    };
    const int n = sizeof(sizes) / sizeof(sizes[0]);
    size_t total = 0;
    for (int i = 0; i < n; i++) total += (size_t)sizes[i] * S;
    double *m = calloc(total, sizeof(double));
    if (!m) { free(h); return NULL; }
    h->mem = m;
    double **slots[] = {
        &h->x, &h->u, &h->sl, &h->su, &h->pi, &h->t, &h->lam,
        &h->rx, &h->ru, &h->rsl, &h->rsu, &h->c, &h->rg, &h->rc,
        &h->P, &h->L, &h->V, &h->W, &h->hl, &h->hu, &h->phi,
        &h->gx, &h->gu, &h->gsl, &h->gsu, &h->p, &h->kv,
        &h->dx, &h->du, &h->dsl, &h->dsu, &h->dpi, &h->dt, &h->dlam,
        &h->dt_aff, &h->dlam_aff,
    };
    for (int i = 0; i < n; i++) { *slots[i] = m; m += (size_t)sizes[i] * S; }
    return h;
}

/* The data of one QP: the stacked column-major blocks of the mapped stage function. */
typedef struct {
    const double *A, *B, *b, *Q, *S, *R, *q, *r, *lbu, *ubu, *C, *lg, *ug, *Z, *zl, *zu;
} qp_data;

#define A_(k, i, j) (d->A[(k) * NX * NX + (j) * NX + (i)])
#define B_(k, i, j) (d->B[(k) * NX * NU + (j) * NX + (i)])
#define Q_(k, i, j) (d->Q[(k) * NX * NX + (j) * NX + (i)])
#define S_(k, i, j) (d->S[(k) * NU * NX + (j) * NU + (i)]) /* input i, state j */
#define R_(k, i, j) (d->R[(k) * NU * NU + (j) * NU + (i)])
#define C_(k, i, j) (d->C[(k) * NG * NX + (j) * NG + (i)])

/* Constraint values g(y) of stage k at (x, u, sl, su) into g[NI] (the stage's own range). */
static inline void stage_g(const usv_ric *h, const qp_data *d, int k, const double *x, const double *u,
                           const double *sl, const double *su, double *g) {
    if (k < h->N) {
        for (int i = 0; i < NU; i++) { g[i] = u[i] - d->lbu[k * NU + i]; g[NU + i] = d->ubu[k * NU + i] - u[i]; }
    }
    if (k > 0) {
        for (int i = 0; i < NG; i++) {
            double cx = 0.0;
            for (int j = 0; j < NX; j++) cx += C_(k, i, j) * x[j];
            g[4 + i] = cx + sl[i] - d->lg[k * NG + i];
            g[7 + i] = d->ug[k * NG + i] - cx + su[i];
            g[10 + i] = sl[i];
            g[13 + i] = su[i];
        }
    }
}

/* The residuals at the iterate; returns the largest of the stationarity, dynamics and
 * inequality residuals in res[0..2] and the largest complementarity product in res[3]. */
static void residuals(usv_ric *h, const qp_data *d, double *res) {
    const int N = h->N;
    double rs = 0.0, re = 0.0, ri = 0.0, rcmax = 0.0;
    for (int k = 0; k <= N; k++) {
        const double *x = h->x + k * NX, *u = h->u + k * NU, *sl = h->sl + k * NG, *su = h->su + k * NG;
        const double *lam = h->lam + k * NI, *t = h->t + k * NI;
        const double *pin = (k < N) ? h->pi + (k + 1) * NX : NULL;
        if (k > 0) {
            double *rx = h->rx + k * NX;
            for (int i = 0; i < NX; i++) {
                double v = d->q[k * NX + i] - h->pi[k * NX + i];
                for (int j = 0; j < NX; j++) v += Q_(k, i, j) * x[j];
                if (k < N) {
                    for (int j = 0; j < NU; j++) v += S_(k, j, i) * u[j];
                    if (i < NA) for (int j = 0; j < NA; j++) v += A_(k, j, i) * pin[j];
                }
                for (int j = 0; j < NG; j++) v -= C_(k, j, i) * (lam[4 + j] - lam[7 + j]);
                rx[i] = v;
                if (fabs(v) > rs) rs = fabs(v);
            }
            double *rsl = h->rsl + k * NG, *rsu = h->rsu + k * NG;
            for (int i = 0; i < NG; i++) {
                rsl[i] = d->Z[k * NG + i] * sl[i] + d->zl[k * NG + i] - lam[4 + i] - lam[10 + i];
                rsu[i] = d->Z[k * NG + i] * su[i] + d->zu[k * NG + i] - lam[7 + i] - lam[13 + i];
                if (fabs(rsl[i]) > rs) rs = fabs(rsl[i]);
                if (fabs(rsu[i]) > rs) rs = fabs(rsu[i]);
            }
        }
        if (k < N) {
            double *ru = h->ru + k * NU;
            for (int i = 0; i < NU; i++) {
                double v = d->r[k * NU + i] - (lam[i] - lam[NU + i]);
                for (int j = 0; j < NU; j++) v += R_(k, i, j) * u[j];
                if (k > 0) for (int j = 0; j < NX; j++) v += S_(k, i, j) * x[j];
                for (int j = 0; j < NX; j++) v += B_(k, j, i) * pin[j];
                ru[i] = v;
                if (fabs(v) > rs) rs = fabs(v);
            }
            const double *xn = h->x + (k + 1) * NX;
            double *c = h->c + k * NX;
            for (int i = 0; i < NX; i++) {
                double v = d->b[k * NX + i] - xn[i];
                if (k > 0 && i < NA) for (int j = 0; j < NA; j++) v += A_(k, i, j) * x[j];
                for (int j = 0; j < NU; j++) v += B_(k, i, j) * u[j];
                c[i] = v;
                if (fabs(v) > re) re = fabs(v);
            }
        }
        double g[NI];
        int lo, hi;
        range_of(h, k, &lo, &hi);
        stage_g(h, d, k, x, u, sl, su, g);
        double *rg = h->rg + k * NI;
        for (int i = lo; i < hi; i++) {
            rg[i] = g[i] - t[i];
            if (fabs(rg[i]) > ri) ri = fabs(rg[i]);
            double tl = t[i] * lam[i];
            if (tl > rcmax) rcmax = tl;
        }
    }
    res[0] = rs;
    res[1] = re;
    res[2] = ri;
    res[3] = rcmax;
}

/* Factorise the Riccati recursion for the weights W = lam / t.  Returns 0, or 1 where a reduced
 * input Hessian is not positive definite. */
static int factorise(usv_ric *h, const qp_data *d) {
    const int N = h->N;
    for (int k = 0; k <= N; k++) {
        int lo, hi;
        range_of(h, k, &lo, &hi);
        double *W = h->W + k * NI;
        for (int i = lo; i < hi; i++) W[i] = h->lam[k * NI + i] / h->t[k * NI + i];
        if (k > 0) {
            for (int i = 0; i < NG; i++) {
                const double w3 = W[4 + i], w4 = W[7 + i];
                const double el = d->Z[k * NG + i] + W[10 + i], eu = d->Z[k * NG + i] + W[13 + i];
                const double hl = el + w3, hu = eu + w4;
                h->hl[k * NG + i] = hl;
                h->hu[k * NG + i] = hu;
                /* w - w^2 / (e + w), written without the cancellation where w >> e */
                h->phi[k * NG + i] = w3 * el / hl + w4 * eu / hu;
            }
        }
    }
    /* P_N = Q_N + C' phi C */
    double *PN = h->P + N * NX * NX;
    for (int j = 0; j < NX; j++)
        for (int i = 0; i < NX; i++) {
            double v = Q_(N, i, j);
            for (int l = 0; l < NG; l++) v += C_(N, l, i) * h->phi[N * NG + l] * C_(N, l, j);
            PN[j * NX + i] = v;
        }
    for (int k = N - 1; k >= 0; k--) {
        const double *Pn = h->P + (k + 1) * NX * NX;
        double PB[NX * NU], BPB[NU * NU];
        for (int j = 0; j < NU; j++)
            for (int i = 0; i < NX; i++) {
                double v = 0.0;
                for (int l = 0; l < NX; l++) v += Pn[l * NX + i] * B_(k, l, j);
                PB[j * NX + i] = v;
            }
        for (int j = 0; j < NU; j++)
            for (int i = 0; i < NU; i++) {
                double v = R_(k, i, j);
                for (int l = 0; l < NX; l++) v += B_(k, l, i) * PB[j * NX + l];
                BPB[j * NU + i] = v;
            }
        const double *W = h->W + k * NI;
        const double r00 = BPB[0] + W[0] + W[2], r10 = 0.5 * (BPB[1] + BPB[2]), r11 = BPB[3] + W[1] + W[3];
        if (!(r00 > 0.0)) return 1;
        const double l11 = sqrt(r00), l21 = r10 / l11, s = r11 - l21 * l21;
        if (!(s > 0.0)) return 1;
        const double l22 = sqrt(s);
        double *L = h->L + k * 3;
        L[0] = l11; L[1] = l21; L[2] = l22;
        if (k == 0) break;
        /* Su = S + B'P A (NU x NX), Qx = Q + C'phi C + A'P A */
        double PA[NX * NA]; /* P A's leading NA columns (the others are 0) */
        for (int j = 0; j < NA; j++) {
            double col[NX] = {0.0};
            for (int l = 0; l < NA; l++) {
                const double a = A_(k, l, j);
                for (int i = 0; i < NX; i++) col[i] += Pn[l * NX + i] * a;
            }
            memcpy(PA + j * NX, col, sizeof(col));
        }
        double *V = h->V + k * NU * NX;
        for (int j = 0; j < NX; j++) {
            double s0 = S_(k, 0, j), s1 = S_(k, 1, j);
            if (j < NA)
                for (int l = 0; l < NX; l++) { s0 += B_(k, l, 0) * PA[j * NX + l]; s1 += B_(k, l, 1) * PA[j * NX + l]; }
            const double v0 = s0 / l11;
            V[j * NU + 0] = v0;
            V[j * NU + 1] = (s1 - l21 * v0) / l22;
        }
        double *P = h->P + k * NX * NX;
        for (int j = 0; j < NX; j++)
            for (int i = 0; i <= j; i++) {
                double v = 0.5 * (Q_(k, i, j) + Q_(k, j, i));
                for (int l = 0; l < NG; l++) v += C_(k, l, i) * h->phi[k * NG + l] * C_(k, l, j);
                if (j < NA) for (int l = 0; l < NA; l++) v += A_(k, l, i) * PA[j * NX + l];
                v -= V[i * NU] * V[j * NU] + V[i * NU + 1] * V[j * NU + 1];
                P[j * NX + i] = v;
                P[i * NX + j] = v;
            }
    }
    return 0;
}

/* One direction for the complementarity target rc (t lam - sigma mu, corrected): the linear
 * terms, the backward vector pass, the forward pass, then dt and dlam. */
static void solve_direction(usv_ric *h, const qp_data *d) {
    const int N = h->N;
    for (int k = 0; k <= N; k++) {
        int lo, hi;
        range_of(h, k, &lo, &hi);
        const double *t = h->t + k * NI, *lam = h->lam + k * NI, *rg = h->rg + k * NI, *rc = h->rc + k * NI;
        double v[NI];
        for (int i = lo; i < hi; i++) v[i] = (rc[i] + lam[i] * rg[i]) / t[i];
        if (k < N)
            for (int i = 0; i < NU; i++) h->gu[k * NU + i] = h->ru[k * NU + i] + v[i] - v[NU + i];
        if (k > 0) {
            const double *W = h->W + k * NI;
            double e[NG];
            for (int i = 0; i < NG; i++) {
                const double gsl = h->rsl[k * NG + i] + v[4 + i] + v[10 + i];
                const double gsu = h->rsu[k * NG + i] + v[7 + i] + v[13 + i];
                h->gsl[k * NG + i] = gsl;
                h->gsu[k * NG + i] = gsu;
                e[i] = v[4 + i] - v[7 + i] - W[4 + i] * gsl / h->hl[k * NG + i] + W[7 + i] * gsu / h->hu[k * NG + i];
            }
            for (int j = 0; j < NX; j++) {
                double s = h->rx[k * NX + j];
                for (int i = 0; i < NG; i++) s += C_(k, i, j) * e[i];
                h->gx[k * NX + j] = s;
            }
        }
    }
    /* backward */
    memcpy(h->p + N * NX, h->gx + N * NX, NX * sizeof(double));
    for (int k = N - 1; k >= 0; k--) {
        const double *Pn = h->P + (k + 1) * NX * NX, *pn = h->p + (k + 1) * NX, *c = h->c + k * NX;
        double pb[NX];
        for (int i = 0; i < NX; i++) {
            double v = pn[i];
            for (int l = 0; l < NX; l++) v += Pn[l * NX + i] * c[l];
            pb[i] = v;
        }
        double ru0 = h->gu[k * NU], ru1 = h->gu[k * NU + 1];
        for (int l = 0; l < NX; l++) { ru0 += B_(k, l, 0) * pb[l]; ru1 += B_(k, l, 1) * pb[l]; }
        const double *L = h->L + k * 3;
        const double k0 = ru0 / L[0], k1 = (ru1 - L[1] * k0) / L[2];
        h->kv[k * NU] = k0;
        h->kv[k * NU + 1] = k1;
        if (k == 0) break;
        const double *V = h->V + k * NU * NX;
        double *p = h->p + k * NX;
        for (int i = 0; i < NX; i++) {
            double v = h->gx[k * NX + i];
            if (i < NA) for (int l = 0; l < NA; l++) v += A_(k, l, i) * pb[l];
            p[i] = v - (V[i * NU] * k0 + V[i * NU + 1] * k1);
        }
    }
    /* forward */
    memset(h->dx, 0, NX * sizeof(double));
    for (int k = 0; k < N; k++) {
        const double *dxk = h->dx + k * NX, *L = h->L + k * 3;
        double a0 = h->kv[k * NU], a1 = h->kv[k * NU + 1];
        if (k > 0) {
            const double *V = h->V + k * NU * NX;
            for (int j = 0; j < NX; j++) { a0 += V[j * NU] * dxk[j]; a1 += V[j * NU + 1] * dxk[j]; }
        }
        /* du = -L'^-1 (V dx + kv) */
        const double u1 = -a1 / L[2], u0 = (-a0 - L[1] * u1) / L[0];
        h->du[k * NU] = u0;
        h->du[k * NU + 1] = u1;
        double *dxn = h->dx + (k + 1) * NX;
        for (int i = 0; i < NX; i++) {
            double v = h->c[k * NX + i] + B_(k, i, 0) * u0 + B_(k, i, 1) * u1;
            if (k > 0 && i < NA) for (int j = 0; j < NA; j++) v += A_(k, i, j) * dxk[j];
            dxn[i] = v;
        }
    }
    memset(h->du + N * NU, 0, NU * sizeof(double));
    for (int k = 1; k <= N; k++) {
        const double *P = h->P + k * NX * NX, *dxk = h->dx + k * NX, *W = h->W + k * NI;
        for (int i = 0; i < NX; i++) {
            double v = h->p[k * NX + i];
            for (int j = 0; j < NX; j++) v += P[j * NX + i] * dxk[j];
            h->dpi[k * NX + i] = v;
        }
        for (int i = 0; i < NG; i++) {
            double cdx = 0.0;
            for (int j = 0; j < NX; j++) cdx += C_(k, i, j) * dxk[j];
            h->dsl[k * NG + i] = -(h->gsl[k * NG + i] + W[4 + i] * cdx) / h->hl[k * NG + i];
            h->dsu[k * NG + i] = -(h->gsu[k * NG + i] - W[7 + i] * cdx) / h->hu[k * NG + i];
        }
    }
    /* dt = D dy + rg, dlam = -(rc + lam dt) / t */
    for (int k = 0; k <= N; k++) {
        int lo, hi;
        range_of(h, k, &lo, &hi);
        double dg[NI];
        if (k < N)
            for (int i = 0; i < NU; i++) { dg[i] = h->du[k * NU + i]; dg[NU + i] = -h->du[k * NU + i]; }
        if (k > 0)
            for (int i = 0; i < NG; i++) {
                double cdx = 0.0;
                for (int j = 0; j < NX; j++) cdx += C_(k, i, j) * h->dx[k * NX + j];
                dg[4 + i] = cdx + h->dsl[k * NG + i];
                dg[7 + i] = -cdx + h->dsu[k * NG + i];
                dg[10 + i] = h->dsl[k * NG + i];
                dg[13 + i] = h->dsu[k * NG + i];
            }
        for (int i = lo; i < hi; i++) {
            const int n = k * NI + i;
            const double dt = dg[i] + h->rg[n];
            h->dt[n] = dt;
            h->dlam[n] = -(h->rc[n] + h->lam[n] * dt) / h->t[n];
        }
    }
}

/* The largest step keeping t and lam nonnegative (infinite where no component decreases). */
static double max_step(const usv_ric *h) {
    double a = INFINITY;
    for (int k = 0; k <= h->N; k++) {
        int lo, hi;
        range_of(h, k, &lo, &hi);
        for (int i = lo; i < hi; i++) {
            const int n = k * NI + i;
            if (h->dt[n] < 0.0) {
                const double s = -h->t[n] / h->dt[n];
                if (s < a) a = s;
            }
            if (h->dlam[n] < 0.0) {
                const double s = -h->lam[n] / h->dlam[n];
                if (s < a) a = s;
            }
        }
    }
    return a;
}

int usv_ric_solve(usv_ric *h, double *A, double *B, double *b, double *Q, double *S, double *R, double *q,
                  double *r, double *lbu, double *ubu, double *C, double *lg, double *ug, double *Z, double *zl,
                  double *zu, double *u, double *x, double *sl, double *su, int *iter) {
    const qp_data dd = {A, B, b, Q, S, R, q, r, lbu, ubu, C, lg, ug, Z, zl, zu}, *d = &dd;
    const int N = h->N, S1 = N + 1;
    for (int k = 1; k < N; k++)
        for (int j = 0; j < NX; j++)
            for (int i = 0; i < NX; i++)
                if ((i >= NA || j >= NA) && A_(k, i, j) != 0.0) { *iter = 0; return 4; }
    /* Cold start: primal 0, t at least thr0 (lam = mu0 / t), as HPIPM's cold start. */
    const double thr0 = 0.1;
    memset(h->x, 0, (size_t)S1 * NX * sizeof(double));
    memset(h->u, 0, (size_t)S1 * NU * sizeof(double));
    memset(h->sl, 0, (size_t)S1 * NG * sizeof(double));
    memset(h->su, 0, (size_t)S1 * NG * sizeof(double));
    memset(h->pi, 0, (size_t)S1 * NX * sizeof(double));
    int m = 0;
    for (int k = 0; k <= N; k++) {
        int lo, hi;
        range_of(h, k, &lo, &hi);
        double g[NI];
        stage_g(h, d, k, h->x + k * NX, h->u + k * NU, h->sl + k * NG, h->su + k * NG, g);
        for (int i = 0; i < NI; i++) {
            const int n = k * NI + i;
            if (i < lo || i >= hi) { h->t[n] = 1.0; h->lam[n] = 0.0; continue; }
            h->t[n] = g[i] > thr0 ? g[i] : thr0;
            h->lam[n] = h->mu0 / h->t[n];
            m++;
        }
    }
    int it = 0, status = 1;
    double res[4];
    for (;;) {
        residuals(h, d, res);
        if (!(isfinite(res[0]) && isfinite(res[1]) && isfinite(res[2]) && isfinite(res[3]))) { status = 3; break; }
        if (res[0] <= h->tol && res[1] <= h->tol && res[2] <= h->tol && res[3] <= h->tol_comp) { status = 0; break; }
        if (it >= h->iter_max) { status = 1; break; }
#ifdef USV_RIC_DEBUG
        fprintf(stderr, "it %d res %.3e %.3e %.3e %.3e\n", it, res[0], res[1], res[2], res[3]);
#endif
        it++;
        double mu = 0.0;
        for (int k = 0; k <= N; k++) {
            int lo, hi;
            range_of(h, k, &lo, &hi);
            for (int i = lo; i < hi; i++) mu += h->t[k * NI + i] * h->lam[k * NI + i];
        }
        mu /= m;
        if (factorise(h, d) != 0) {
            /* Close to the solution the weights lam / t of the active rows grow past what the
             * recursion resolves in double precision; an iterate already within 100 times the
             * tolerances is the answer, anything else is a failure. */
            const double f = 100.0;
            const int near = res[0] <= f * h->tol && res[1] <= f * h->tol && res[2] <= f * h->tol &&
                             res[3] <= f * h->tol_comp;
#ifdef USV_RIC_DEBUG
            fprintf(stderr, "factorise failed (near: %d)\n", near);
#endif
            status = near ? 0 : 3;
            break;
        }
        /* predictor: rc = t lam */
        for (int n = 0; n < S1 * NI; n++) h->rc[n] = h->t[n] * h->lam[n];
        solve_direction(h, d);
        double a = max_step(h), mu_aff = 0.0;
        if (a > 1.0) a = 1.0;
        for (int k = 0; k <= N; k++) {
            int lo, hi;
            range_of(h, k, &lo, &hi);
            for (int i = lo; i < hi; i++) {
                const int n = k * NI + i;
                mu_aff += (h->t[n] + a * h->dt[n]) * (h->lam[n] + a * h->dlam[n]);
            }
        }
        mu_aff /= m;
        double sigma = mu_aff / mu;
        sigma = sigma * sigma * sigma;
        if (sigma > 1.0) sigma = 1.0;
        memcpy(h->dt_aff, h->dt, (size_t)S1 * NI * sizeof(double));
        memcpy(h->dlam_aff, h->dlam, (size_t)S1 * NI * sizeof(double));
        /* corrector: rc = t lam + dt_aff dlam_aff - sigma mu */
        /* The centring target never below a tenth of the complementarity tolerance: past it the
         * weights lam / t of the active rows grow beyond what the recursion resolves (measured:
         * max t lam driven to 1e-26, weights to 1e33, then the factorisation failed). */
        double target = sigma * mu;
        if (target < 0.1 * h->tol_comp) target = 0.1 * h->tol_comp;
        for (int n = 0; n < S1 * NI; n++) h->rc[n] = h->t[n] * h->lam[n] + h->dt_aff[n] * h->dlam_aff[n] - target;
        solve_direction(h, d);
        /* 0.995 of the way to the boundary, at most a full step: a step of exactly the largest
         * length would put a t or a lam on 0 (and W = lam / t at infinity, or lam stuck there). */
        a = 0.995 * max_step(h);
        if (a > 1.0) a = 1.0;
        for (int n = 0; n < S1 * NX; n++) { h->x[n] += a * h->dx[n]; h->pi[n] += a * h->dpi[n]; }
        for (int n = 0; n < S1 * NU; n++) h->u[n] += a * h->du[n];
        for (int n = 0; n < S1 * NG; n++) { h->sl[n] += a * h->dsl[n]; h->su[n] += a * h->dsu[n]; }
        for (int k = 0; k <= N; k++) {
            int lo, hi;
            range_of(h, k, &lo, &hi);
            for (int i = lo; i < hi; i++) {
                const int n = k * NI + i;
                h->t[n] += a * h->dt[n];
                h->lam[n] += a * h->dlam[n];
            }
        }
    }
    *iter = it;
    memcpy(u, h->u, (size_t)S1 * NU * sizeof(double));
    memcpy(x, h->x, (size_t)S1 * NX * sizeof(double));
    memcpy(sl, h->sl, (size_t)S1 * NG * sizeof(double));
    memcpy(su, h->su, (size_t)S1 * NG * sizeof(double));
    return status;
}

/* The QP's answer (u, x, sl, su in the solver's stage layout, from either solver) as the step of
 * the NLP's variables, with what the line search needs of it (baselines/mpc/ocp_qp.py:
 * StageQP.direction).  Z holds the stages' unknowns at the linearisation point (13 per stage:
 * pose and velocity, previous input over the cap, input over the cap, slack), grad, hess, gap,
 * band and cost the mapped stage function's outputs.  Writes
 *   d   (11 N): the inputs' change in N and N m (clipped onto the cap), the states', the slacks';
 *   dz  (13 (N + 1)): the same in the stage layout;
 *   res (5): f(w), the l1 violation at w, grad' dz, dz' (H + mu) dz, the largest scaled change.
 * The NLP's slack is the larger of the solver's pair, put on 0 within snap of it. */
#define NZ 13
void usv_stage_direction(int N, const double *u, const double *x, const double *sl, const double *su,
                         const double *Z, const double *cap, const double *grad, const double *hess,
                         const double *gap, const double *band, const double *cost, double mu, double snap,
                         double *d, double *dz, double *res) {
    const int S = N + 1;
    memset(dz, 0, (size_t)S * NZ * sizeof(double));
    double step = 0.0, sq = 0.0;
    for (int k = 0; k < N; k++)
        for (int i = 0; i < NU; i++) {
            const double ut = Z[k * NZ + 8 + i];
            double v = ut + u[k * NU + i];
            v = v < -1.0 ? -1.0 : (v > 1.0 ? 1.0 : v);
            const double du = v - ut;
            dz[k * NZ + 8 + i] = du;
            dz[(k + 1) * NZ + 6 + i] = du;
            d[k * NU + i] = du * cap[i];
            if (fabs(du) > step) step = fabs(du);
            sq += du * du;
        }
    for (int k = 1; k <= N; k++) {
        for (int i = 0; i < 6; i++) {
            dz[k * NZ + i] = x[k * NX + i];
            d[NU * N + (k - 1) * 6 + i] = x[k * NX + i];
        }
        for (int i = 0; i < NG; i++) {
            double sn = sl[k * NG + i] > su[k * NG + i] ? sl[k * NG + i] : su[k * NG + i];
            if (sn < snap) sn = 0.0;
            const double ds = sn - Z[k * NZ + 10 + i];
            dz[k * NZ + 10 + i] = ds;
            d[8 * N + (k - 1) * NG + i] = ds;
            if (fabs(ds) > step) step = fabs(ds);
            sq += ds * ds;
        }
    }
    double dhd = mu * sq, gtd = 0.0, viol = 0.0, f = 0.0;
    for (int k = 0; k < S; k++) {
        const double *H = hess + (size_t)k * NZ * NZ, *z = dz + k * NZ;
        for (int j = 0; j < NZ; j++) {
            double hz = 0.0;
            for (int i = 0; i < NZ; i++) hz += H[j * NZ + i] * z[i];
            dhd += z[j] * hz;
            gtd += grad[k * NZ + j] * z[j];
        }
        f += cost[k];
        if (k < N)
            for (int i = 0; i < 6; i++) viol += fabs(gap[k * 8 + i]);
        if (k > 0)
            for (int i = 0; i < 6; i++) viol += band[k * 6 + i] < 0.0 ? -band[k * 6 + i] : 0.0;
    }
    res[0] = f;
    res[1] = viol;
    res[2] = gtd;
    res[3] = dhd;
    res[4] = step;
}
