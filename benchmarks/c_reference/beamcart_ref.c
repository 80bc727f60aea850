/* A C port of beamcart's compiled loop and right-hand side: the "C limit" of the same algorithm.
 *
 * Reads one problem written by benchmarks/bench_work_precision.py (the kernel's arrays, the
 * tableau's loop arrays, the options, the initial state and the sample times), integrates it
 * `repeat` times with the same adaptive embedded Runge-Kutta loop as beamcart.integrate.rk_run
 * (SciPy's step-size controller, SciPy's initial step, y_new formed as stage s, dense output
 * only for steps that contain samples) on the same right-hand side as beamcart.model.rhs_arrays
 * (closed-form clamped-free modes, spring-mass load, small-slope formulations, piecewise-polynomial motion and gains, the Sherman-Morrison
 * solve), in the same order of operations, and writes the samples.
 *
 *   cc -O3 -march=native -ffp-contract=off -o beamcart_ref beamcart_ref.c -lm
 *   ./beamcart_ref problem.bin samples.bin repeat
 *
 * -ffp-contract=off: no fused multiply-adds, as numba (no fast-math flags) compiles the kernel;
 * with it the two take the same steps up to libm rounding. Output on stdout: one line
 * "steps nfev rejected cpu_seconds_min cpu_seconds_per_rhs_call" (the last from a tight loop
 * over the RHS alone at the initial state).
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

/* beamcart.model.PAR_FIELDS; after them 4 constants per mode, then the n modal loads of the
 * beam's own weight (gravity * int phi_i dx) */
enum { P_M, P_WP2, P_WQ2, P_PE, P_QE, P_LAGR, P_ANALYTIC, P_LOAD, P_G, P_EXACT, N_PAR };
enum { G_KP, G_KQ, G_KDP, G_KDQ, N_GAIN };

typedef struct {
    int64_t n;  /* modes */
    double *par, *stiff, *k;
    int64_t mp, mo, mch; double *mb, *mc;   /* motion: pieces, order, channels */
    int64_t gp, go, gch; double *gb, *gc;   /* gains */
    /* workspace */
    double *ph, ev[3], gv[3 * N_GAIN], *f;
} Model;

typedef struct {
    int64_t S, s, degree, error_kind;
    double *A, *b, *c, *e1, *e2, *P, err_exp;
} Tab;

static double cpu_now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* beamcart.piecewise.pp_eval: held outside the breaks, searchsorted(side="right") - 1 inside */
static inline void pp_eval(const double *breaks, const double *coeffs, int64_t np_, int64_t order,
                           int64_t nch, double t, double *out) {
    int64_t k;
    double tau;
    int hold = 0;
    if (t <= breaks[0]) {
        k = 0; tau = 0.0; hold = t < breaks[0];
    } else if (t >= breaks[np_]) {
        k = np_ - 1; tau = breaks[np_] - breaks[k]; hold = t > breaks[np_];
    } else {
        int64_t lo = 0, hi = np_ + 1; /* first index with breaks[i] > t */
        while (lo < hi) {
            int64_t mid = (lo + hi) / 2;
            if (breaks[mid] <= t) lo = mid + 1; else hi = mid;
        }
        k = lo - 1;
        tau = t - breaks[k];
    }
    for (int64_t c = 0; c < nch; c++) {
        double v = 0.0, d1 = 0.0, d2 = 0.0;
        for (int64_t j = order - 1; j >= 0; j--) {
            d2 = d2 * tau + 2.0 * d1;
            d1 = d1 * tau + v;
            v = v * tau + coeffs[(k * order + j) * nch + c];
        }
        out[c] = v;
        out[nch + c] = hold ? 0.0 : d1;
        out[2 * nch + c] = hold ? 0.0 : d2;
    }
}

/* beamcart.model.rhs_arrays (closed-form modes only) */
static inline int rhs(Model *md, double t, const double *y, double *dy) {
    const int64_t n = md->n;
    const double *par = md->par;
    double *ph = md->ph, *ev = md->ev, *gv = md->gv, *f = md->f;
    pp_eval(md->mb, md->mc, md->mp, md->mo, md->mch, t, ev);
    pp_eval(md->gb, md->gc, md->gp, md->go, md->gch, t, gv);
    const double s = ev[0];
    for (int64_t i = 0; i < n; i++) { /* beamcart.basis.mode_eval */
        const double *c = par + N_PAR + 4 * i;
        const double kk = md->k[i], ek = c[0], sigma = c[1], a = c[2], den = c[3];
        const double yy = kk * s;
        const double ey = exp(-yy);
        const double eyk = ek / ey;
        const double eymk = ey * ek;
        const double rs = (eyk - eymk) / den;
        const double rc = (eyk + eymk) / den;
        const double sy = sin(yy), cy = cos(yy);
        ph[i] = ey + a * rs - cy + sigma * sy;
        ph[n + i] = kk * (-ey + a * rc + sy + sigma * cy);
        ph[2 * n + i] = kk * kk * (ey + a * rs + cy - sigma * sy);
    }
    double th = 0.0, vt = 0.0, a1 = 0.0, c2 = 0.0;
    for (int64_t i = 0; i < n; i++) {
        const double al = y[2 + i], ald = y[n + 4 + i];
        th += ph[n + i] * al;
        vt += ph[i] * ald;
        a1 += ph[n + i] * ald;
        c2 += ph[2 * n + i] * al;
    }
    const double sd = ev[1], sdd = ev[2];
    const double m = par[P_M];
    const double p = y[0], q = y[1], pd = y[n + 2], qd = y[n + 3];
    const double wp2 = par[P_WP2] - gv[G_KP];
    const double wq2 = par[P_WQ2] - gv[G_KQ];
    const double lagr = par[P_LAGR];
    const double grav = par[P_G];
    const double *gw = par + N_PAR + 4 * n; /* the beam's own weight, modal loads */
    const double fp = -m * (sdd + sd * a1 * th + vt * (sd * c2 + a1) + wp2 * (p - par[P_PE]) +
                            gv[G_KDP] * pd);
    const double fq = -m * (sd * a1 + wq2 * (q - par[P_QE]) + gv[G_KDQ] * qd + grav);
    const double g0 = sdd * th + sd * (sd + pd) * c2 + (2.0 * sd + pd) * a1 + grav;
    const double g1 = lagr * (sd * (sd + pd) * th - pd * vt + sd * qd);
    const double u = th * fp + fq;
    double phr = 0.0, phi2 = 0.0;
    for (int64_t i = 0; i < n; i++) {
        const double f0 = ph[i];
        const double r = -md->stiff[i] * y[2 + i] - gw[i] - m * (f0 * g0 + ph[n + i] * g1) - f0 * u;
        f[2 + i] = r;
        phr += f0 * r;
        phi2 += f0 * f0;
    }
    const double mth2 = m * th * th;
    const double d = 1.0 - mth2 * phi2;
    if (!(d > 0.0)) return 1;
    const double w = phr / d;
    const double cc = mth2 * w;
    for (int64_t i = 0; i < n; i++) f[2 + i] += cc * ph[i];
    f[0] = fp / m - th * w;
    f[1] = fq / m - w;
    const int64_t nx = n + 2;
    for (int64_t i = 0; i < nx; i++) {
        dy[i] = y[nx + i];
        dy[nx + i] = f[i];
    }
    return 0;
}

typedef struct {
    double rtol, atol, max_step, h_floor, y_limit, t_end;
} Opts;

static double initial_step(Model *md, double t0, const double *y0, const double *f0, double t_bound,
                           double q, const Opts *o, double *y1, double *f1, int64_t n) {
    double interval = fabs(t_bound - t0);
    if (interval == 0.0) return 0.0;
    double d0 = 0.0, d1 = 0.0;
    for (int64_t i = 0; i < n; i++) {
        double sc = o->atol + fabs(y0[i]) * o->rtol;
        d0 += (y0[i] / sc) * (y0[i] / sc);
        d1 += (f0[i] / sc) * (f0[i] / sc);
    }
    d0 = sqrt(d0 / n);
    d1 = sqrt(d1 / n);
    double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    h0 = fmin(h0, interval);
    for (int64_t i = 0; i < n; i++) y1[i] = y0[i] + h0 * f0[i];
    rhs(md, t0 + h0, y1, f1);
    double d2 = 0.0;
    for (int64_t i = 0; i < n; i++) {
        double sc = o->atol + fabs(y0[i]) * o->rtol;
        d2 += ((f1[i] - f0[i]) / sc) * ((f1[i] - f0[i]) / sc);
    }
    d2 = sqrt(d2 / n) / h0;
    double h1;
    if (d1 <= 1e-15 && d2 <= 1e-15) h1 = fmax(1e-6, h0 * 1e-3);
    else h1 = pow(0.01 / fmax(d1, d2), 1.0 / (q + 1));
    double h = fmin(100.0 * h0, h1);
    h = fmin(h, interval);
    return fmin(h, o->max_step);
}

static double error_norm(const Tab *tb, const double *K, const double *scale, double h, int64_t n,
                         double *a5, double *a3) {
    const int64_t n1 = tb->s + 1;
    for (int64_t i = 0; i < n; i++) { a5[i] = 0.0; a3[i] = 0.0; }
    if (tb->error_kind == 1) {
        for (int64_t j = 0; j < n1; j++)
            for (int64_t i = 0; i < n; i++) {
                a5[i] += tb->e1[j] * K[j * n + i];
                a3[i] += tb->e2[j] * K[j * n + i];
            }
        double e5 = 0.0, e3 = 0.0;
        for (int64_t i = 0; i < n; i++) {
            e5 += (a5[i] / scale[i]) * (a5[i] / scale[i]);
            e3 += (a3[i] / scale[i]) * (a3[i] / scale[i]);
        }
        if (e5 == 0.0 && e3 == 0.0) return 0.0;
        return fabs(h) * e5 / sqrt((e5 + 0.01 * e3) * n);
    }
    for (int64_t j = 0; j < n1; j++)
        for (int64_t i = 0; i < n; i++) a5[i] += tb->e1[j] * K[j * n + i];
    double e = 0.0;
    for (int64_t i = 0; i < n; i++) e += (h * a5[i] / scale[i]) * (h * a5[i] / scale[i]);
    return sqrt(e / n);
}

static void stage_input(const Tab *tb, int64_t s, const double *K, const double *y, double h,
                        double *acc, double *out, int64_t n) {
    for (int64_t i = 0; i < n; i++) acc[i] = 0.0;
    for (int64_t j = 0; j < s; j++) {
        const double a = tb->A[s * tb->S + j];
        for (int64_t i = 0; i < n; i++) acc[i] += a * K[j * n + i];
    }
    for (int64_t i = 0; i < n; i++) out[i] = y[i] + h * acc[i];
}

/* beamcart.integrate.rk_run over [0, t_end] in one call (no pauses) */
static int run(Model *md, const Tab *tb, const Opts *o, const double *y0, const double *t_out,
               int64_t n_out, double *y_out, int64_t *steps, int64_t *nfev, int64_t *nrej) {
    const int64_t n = 2 * (md->n + 2), S = tb->S, ns = tb->s, deg = tb->degree;
    double *K = calloc(S * n, sizeof(double)), *Q = calloc(deg * n, sizeof(double));
    double *y = malloc(n * sizeof(double)), *f = malloc(n * sizeof(double));
    double *ytmp = malloc(n * sizeof(double)), *ynew = malloc(n * sizeof(double));
    double *fnew = malloc(n * sizeof(double)), *scale = malloc(n * sizeof(double));
    double *acc = malloc(n * sizeof(double));
    memcpy(y, y0, n * sizeof(double));
    memcpy(y_out, y0, n * sizeof(double));
    int64_t i_out = 1;
    *steps = 0; *nfev = 0; *nrej = 0;
    rhs(md, 0.0, y, f);
    *nfev += 1;
    double t = 0.0, t_bound = o->t_end;
    double q = -1.0 / tb->err_exp - 1.0;
    double h_abs = initial_step(md, t, y, f, t_bound, q, o, ytmp, fnew, n);
    *nfev += 1;
    int code = 1;
    while (1) {
        if (t >= t_bound) break;
        double min_step = fmax(10.0 * fabs(nextafter(t, INFINITY) - t), o->h_floor);
        h_abs = fmin(h_abs, o->max_step);
        h_abs = fmax(h_abs, min_step);
        int accepted = 0, rejected = 0, singular = 0;
        double h = 0.0, t_new = t;
        while (!accepted) {
            if (h_abs < min_step) { code = singular ? -3 : -1; goto done; }
            t_new = t + h_abs;
            if (t_new > t_bound) t_new = t_bound;
            h = t_new - t;
            h_abs = fabs(h);
            int st = 0;
            for (int64_t i = 0; i < n; i++) K[i] = f[i];
            for (int64_t s = 1; s <= ns; s++) {
                stage_input(tb, s, K, y, h, acc, ytmp, n);
                double ts = (s == ns) ? t_new : t + tb->c[s] * h;
                st = rhs(md, ts, ytmp, K + s * n);
                if (st) break;
            }
            *nfev += ns;
            double err = INFINITY;
            if (st) singular = 1;
            else {
                singular = 0;
                int finite = 1;
                for (int64_t i = 0; i < n; i++) {
                    ynew[i] = ytmp[i];
                    if (!(isfinite(ynew[i]) && isfinite(K[ns * n + i]))) finite = 0;
                    scale[i] = o->atol + fmax(fabs(y[i]), fabs(ynew[i])) * o->rtol;
                }
                if (finite) err = error_norm(tb, K, scale, h, n, acc, ytmp);
            }
            if (err < 1.0) {
                double factor = err == 0.0 ? 10.0 : fmin(10.0, 0.9 * pow(err, tb->err_exp));
                if (rejected) factor = fmin(1.0, factor);
                h_abs *= factor;
                accepted = 1;
            } else {
                if (!isfinite(err)) {
                    if (h_abs <= min_step * 1.0000001) { code = singular ? -3 : -2; goto done; }
                    h_abs = fmax(h_abs * 0.2, min_step);
                } else {
                    h_abs *= fmax(0.2, 0.9 * pow(err, tb->err_exp));
                }
                rejected = 1;
                *nrej += 1;
            }
        }
        if (i_out < n_out && t_out[i_out] <= t_new) {
            for (int64_t s = ns + 1; s < S; s++) {
                stage_input(tb, s, K, y, h, acc, ytmp, n);
                rhs(md, t + tb->c[s] * h, ytmp, K + s * n);
            }
            *nfev += S - ns - 1;
            for (int64_t r = 0; r < deg; r++) {
                for (int64_t i = 0; i < n; i++) Q[r * n + i] = 0.0;
                for (int64_t j = 0; j < S; j++) {
                    const double pj = tb->P[j * deg + r];
                    for (int64_t i = 0; i < n; i++) Q[r * n + i] += pj * K[j * n + i];
                }
            }
            while (i_out < n_out && t_out[i_out] <= t_new) {
                double x = (t_out[i_out] - t) / h;
                for (int64_t i = 0; i < n; i++) {
                    double v = Q[(deg - 1) * n + i];
                    for (int64_t r = deg - 2; r >= 0; r--) v = v * x + Q[r * n + i];
                    y_out[i_out * n + i] = y[i] + h * v * x;
                }
                i_out++;
            }
        }
        t = t_new;
        int big = 0;
        for (int64_t i = 0; i < n; i++) {
            y[i] = ynew[i];
            f[i] = K[ns * n + i];
            if (fabs(ynew[i]) > o->y_limit) big = 1;
        }
        *steps += 1;
        if (big) { code = -4; break; }
    }
done:
    free(K); free(Q); free(y); free(f); free(ytmp); free(ynew); free(fnew); free(scale); free(acc);
    return code;
}

static double *rd(FILE *fp, int64_t count) {
    double *a = malloc((count > 0 ? count : 1) * sizeof(double));
    if (fread(a, sizeof(double), count, fp) != (size_t)count) { fprintf(stderr, "short read\n"); exit(2); }
    return a;
}

static int64_t rdi(FILE *fp) {
    int64_t v;
    if (fread(&v, sizeof(v), 1, fp) != 1) { fprintf(stderr, "short read\n"); exit(2); }
    return v;
}

int main(int argc, char **argv) {
    if (argc < 4) { fprintf(stderr, "usage: %s problem.bin samples.bin repeat\n", argv[0]); return 2; }
    FILE *fp = fopen(argv[1], "rb");
    if (!fp) { perror(argv[1]); return 2; }
    Model md;
    Tab tb;
    Opts o;
    md.n = rdi(fp);
    md.mp = rdi(fp); md.mo = rdi(fp); md.mch = rdi(fp);
    md.gp = rdi(fp); md.go = rdi(fp); md.gch = rdi(fp);
    tb.S = rdi(fp); tb.s = rdi(fp); tb.degree = rdi(fp); tb.error_kind = rdi(fp);
    int64_t n_out = rdi(fp);
    const int64_t n = md.n;
    md.par = rd(fp, N_PAR + 5 * n);
    md.stiff = rd(fp, n);
    md.k = rd(fp, n);
    md.mb = rd(fp, md.mp + 1);
    md.mc = rd(fp, md.mp * md.mo * md.mch);
    md.gb = rd(fp, md.gp + 1);
    md.gc = rd(fp, md.gp * md.go * md.gch);
    tb.A = rd(fp, tb.S * tb.S);
    tb.b = rd(fp, tb.s);
    tb.c = rd(fp, tb.S);
    tb.e1 = rd(fp, tb.s + 1);
    tb.e2 = rd(fp, tb.s + 1);
    tb.P = rd(fp, tb.S * tb.degree);
    double *sc = rd(fp, 7);
    tb.err_exp = sc[0]; o.rtol = sc[1]; o.atol = sc[2]; o.max_step = sc[3]; o.h_floor = sc[4];
    o.y_limit = sc[5]; o.t_end = sc[6];
    const int64_t ny = 2 * (n + 2);
    double *y0 = rd(fp, ny);
    double *t_out = rd(fp, n_out);
    fclose(fp);
    if (md.par[P_ANALYTIC] == 0.0 || md.par[P_LOAD] != 0.0 || md.par[P_EXACT] != 0.0) {
        fprintf(stderr, "only the closed-form basis and the spring-mass load are ported\n");
        return 2;
    }
    md.ph = calloc(3 * n, sizeof(double));
    md.f = calloc(n + 2, sizeof(double));
    double *y_out = calloc(n_out * ny, sizeof(double));
    int repeat = atoi(argv[3]);
    double best = INFINITY;
    int64_t steps = 0, nfev = 0, nrej = 0;
    int code = 0;
    for (int r = 0; r < repeat; r++) {
        double c0 = cpu_now();
        code = run(&md, &tb, &o, y0, t_out, n_out, y_out, &steps, &nfev, &nrej);
        double c1 = cpu_now() - c0;
        if (c1 < best) best = c1;
    }
    /* the RHS alone, as the benchmark of the compiled RHS does (same state, t = 0.37 + 1e-6 i) */
    double *dy = malloc(ny * sizeof(double));
    const int64_t reps = 1000000;
    double accum = 0.0, c0 = cpu_now();
    for (int64_t i = 0; i < reps; i++) {
        rhs(&md, 0.37 + 1e-6 * i, y0, dy);
        accum += dy[5];
    }
    double per = (cpu_now() - c0) / reps;
    FILE *fo = fopen(argv[2], "wb");
    if (!fo) { perror(argv[2]); return 2; }
    fwrite(y_out, sizeof(double), n_out * ny, fo);
    fclose(fo);
    printf("%d %lld %lld %lld %.9g %.9g %g\n", code, (long long)steps, (long long)nfev,
           (long long)nrej, best, per, accum * 0.0);
    return 0;
}
