/* One control step of twoarm_mj's reference loop in C, equation for equation:
 *
 *   terms()     twoarm_mj/loop/terms.py       H, C, J, J' (mj_fullM, mj_jacSite, mj_jacDot), F (Eq. 13)
 *   control()   twoarm_mj/loop/reference.py   sensing; the leader's computed torque (Eqs. 8-10) and
 *               twoarm_mj/laws/*.py           the follower's direct force law (Eqs. 15-17); limits
 *   check()     twoarm_mj/loop/divergence.py  the same codes in the same order
 */
#include <math.h>
#include <string.h>

#include "step.h"

void mv(const double A[9], const double x[3], double y[3]) {
  for (int i = 0; i < 3; i++) y[i] = A[3*i]*x[0] + A[3*i+1]*x[1] + A[3*i+2]*x[2];
}

static void mtv(const double A[9], const double x[3], double y[3]) {  /* A^T x */
  for (int j = 0; j < 3; j++) y[j] = A[j]*x[0] + A[3+j]*x[1] + A[6+j]*x[2];
}

static double det3(const double A[9]) {  /* laws/linalg.py */
  double a = A[0], b = A[1], c = A[2], d = A[3], e = A[4], f = A[5], g = A[6], h = A[7], i = A[8];
  return a*(e*i - f*h) - b*(d*i - f*g) + c*(d*h - e*g);
}

static int solve3(const double A[9], const double y[3], double x[3]) {  /* laws/linalg.py */
  double a = A[0], b = A[1], c = A[2], d = A[3], e = A[4], f = A[5], g = A[6], h = A[7], i = A[8];
  double c00 = e*i - f*h, c01 = f*g - d*i, c02 = d*h - e*g;
  double det = a*c00 + b*c01 + c*c02;
  if (det == 0.0 || det != det) return 0;
  x[0] = (c00*y[0] + (c*h - b*i)*y[1] + (b*f - c*e)*y[2]) / det;
  x[1] = (c01*y[0] + (a*i - c*g)*y[1] + (c*d - a*f)*y[2]) / det;
  x[2] = (c02*y[0] + (b*g - a*h)*y[1] + (a*e - b*d)*y[2]) / det;
  return 1;
}

double norm3(const double x[3]) { return sqrt(x[0]*x[0] + x[1]*x[1] + x[2]*x[2]); }

double nanmax_abs3(const double x[3]) {  /* numpy's max: NaN if any element is NaN */
  double m = fabs(x[0]);
  for (int i = 1; i < 3; i++) {
    double v = fabs(x[i]);
    if (v > m || v != v) m = v;
    if (m != m) return m;
  }
  return m;
}

static void planar(const mjtNum* jacp, const mjtNum* jacr, int nv, int v0, double J[9]) {
  for (int j = 0; j < 3; j++) {
    J[j] = jacp[v0 + j];
    J[3 + j] = jacp[nv + v0 + j];
    J[6 + j] = jacr[2*nv + v0 + j];
  }
}

/* Terms.update: the terms at the data's state (position and velocity stages done) */
static void terms(const mjModel* m, mjData* d, const tm_params* P, const double kpp[3], double rest_phi,
                  terms_t* t) {
  int nv = m->nv;
  mj_markStack(d);
  mjtNum* M = mj_stackAllocNum(d, nv*nv);
  mjtNum* jp = mj_stackAllocNum(d, 3*nv);
  mjtNum* jr = mj_stackAllocNum(d, 3*nv);
  mj_fullM(m, d, M);
  for (int i = 0; i < 3; i++) {
    for (int j = 0; j < 3; j++) {
      t->H_b[3*i + j] = M[(P->vb + i)*nv + P->vb + j];
      t->H_a[3*i + j] = M[(P->va + i)*nv + P->va + j];
    }
    t->C_b[i] = d->qfrc_bias[P->vb + i];
    t->C_a[i] = d->qfrc_bias[P->va + i];
  }
  const mjtNum* p_a = d->site_xpos + 3*P->site_a;
  const mjtNum* p_g = d->site_xpos + 3*P->site_g;
  mj_jacSite(m, d, jp, jr, P->site_a);
  planar(jp, jr, nv, P->va, t->J_a);
  mj_jacSite(m, d, jp, jr, P->site_g);
  planar(jp, jr, nv, P->vb, t->J_g);
  mj_jacDot(m, d, jp, jr, p_a, P->body_a);
  planar(jp, jr, nv, P->va, t->J_a_dot);
  mj_jacDot(m, d, jp, jr, p_g, P->body_g);
  planar(jp, jr, nv, P->vb, t->J_g_dot);
  mj_freeStack(d);
  t->F[0] = kpp[0] * (p_a[0] - p_g[0]);
  t->F[1] = kpp[1] * (p_a[1] - p_g[1]);
  t->F[2] = kpp[2] * (d->ten_length[P->ten_phi] - rest_phi);
  double va[3], vg[3];
  mv(t->J_a, d->qvel + P->va, va);
  mv(t->J_g, d->qvel + P->vb, vg);
  for (int i = 0; i < 3; i++) t->F_dot[i] = kpp[i] * (va[i] - vg[i]);
}

/* Terms.solve_leader / solve_follower: one arm's block of M^-1 y (M is block diagonal) */
void solve_arm(const mjModel* m, mjData* d, int v0, const double y[3], double x[3]) {
  int nv = m->nv;
  mj_markStack(d);
  mjtNum* gen = mj_stackAllocNum(d, nv);
  mjtNum* acc = mj_stackAllocNum(d, nv);
  memset(gen, 0, nv*sizeof(mjtNum));
  for (int i = 0; i < 3; i++) gen[v0 + i] = y[i];
  mj_solveM(m, d, acc, gen, 1);
  for (int i = 0; i < 3; i++) x[i] = acc[v0 + i];
  mj_freeStack(d);
}

static int clip3(double tau[3], const double lim[3]) {  /* sensing.clip; NaN counts as clipped */
  int n = 0;
  for (int i = 0; i < 3; i++) {
    double c = tau[i] > lim[i] ? lim[i] : (tau[i] < -lim[i] ? -lim[i] : tau[i]);
    n += c != tau[i];
    tau[i] = c;
  }
  return n;
}


/* reference.run_reference, one control step: terms, sensing, both laws, limits */
void control(const mjModel* m, mjData* d, tm_run* r, int k, step_t* s) {
  const tm_params* P = &r->par;
  const tm_inputs* I = &r->inp;
  int w = k - I->k0;
  terms_t ctl_;
  const terms_t* ctl = &s->plant;
  const mjModel* cm = m;
  mjData* cd = d;
  terms(m, d, P, P->kpp, P->rest_phi, &s->plant);
  if (P->controller_model) {  /* the controllers' model at the measured state */
    cm = P->controller_model;
    cd = P->controller_data;
    memcpy(cd->qpos, d->qpos, m->nq*sizeof(mjtNum));
    memcpy(cd->qvel, d->qvel, m->nv*sizeof(mjtNum));
    mj_fwdPosition(cm, cd);
    mj_fwdVelocity(cm, cd);
    terms(cm, cd, P, P->controller_kpp, P->controller_rest_phi, &ctl_);
    ctl = &ctl_;
  }
  /* sensing.ForceSensor.read */
  double F_dot_meas[3];
  for (int i = 0; i < 3; i++) {
    s->F_meas[i] = s->plant.F[i] + P->bias[i];
    if (I->noise) s->F_meas[i] = s->F_meas[i] + I->noise[3*w + i];
    F_dot_meas[i] = ctl->F_dot[i];
  }
  if (P->alpha >= 0) {
    for (int i = 0; i < 3; i++) {
      if (!r->st.filt_set) {
        r->st.F_filt[i] = s->F_meas[i];
        r->st.F_dot_filt[i] = F_dot_meas[i];
      } else {
        r->st.F_filt[i] += P->alpha * (s->F_meas[i] - r->st.F_filt[i]);
        r->st.F_dot_filt[i] += P->alpha * (F_dot_meas[i] - r->st.F_dot_filt[i]);
      }
      s->F_meas[i] = r->st.F_filt[i];
      F_dot_meas[i] = r->st.F_dot_filt[i];
    }
    r->st.filt_set = 1;
  }
  /* leader: computed_torque.ComputedTorque, Eq. 8 */
  const double* q_b = d->qpos + P->qb;
  const double* qd_b = d->qvel + P->vb;
  const double* qd_a = d->qvel + P->va;
  double Hu[3];
  for (int i = 0; i < 3; i++) {
    s->e[i] = q_b[i] - I->q_des[3*w + i];
    s->ed[i] = qd_b[i] - I->qd_des[3*w + i];
    s->u[i] = I->qdd_des[3*w + i] - P->kdb[i]*s->ed[i] - P->kpb[i]*s->e[i];
  }
  mv(ctl->H_b, s->u, Hu);
  for (int i = 0; i < 3; i++) s->tau_b[i] = Hu[i] + ctl->C_b[i];
  /* follower: direct_force.DirectForce, Eq. 16, with its feed-forward */
  double gF[3], y[3], t1[3], t2[3];
  mtv(ctl->J_g, s->F_meas, gF);
  solve_arm(cm, cd, P->vb, gF, s->react);  /* H_b*^-1 J_g^T F (Eq. 10) */
  if (P->follower_law == TM_PAPER) {
    mv(ctl->J_g, s->react, s->a_ff);
  } else {  /* J_g H_b*^-1 (tau_b - C_b* + J_g^T F) + J_g' q_b' */
    for (int i = 0; i < 3; i++) y[i] = s->tau_b[i] - ctl->C_b[i] + gF[i];
    solve_arm(cm, cd, P->vb, y, t2);
    mv(ctl->J_g, t2, t1);
    mv(ctl->J_g_dot, qd_b, t2);
    for (int i = 0; i < 3; i++) s->a_ff[i] = t1[i] + t2[i];
  }
  double x_acc[3], rate[3];
  if (P->follower_law == TM_PAPER) {  /* c = J_a' J_a^-1 K_pp^-1 F': only F''s part of J_a' q_a' */
    for (int i = 0; i < 3; i++) rate[i] = F_dot_meas[i] / P->controller_kpp[i];
    if (solve3(ctl->J_a, rate, y)) mv(ctl->J_a_dot, y, t1);
    else for (int i = 0; i < 3; i++) t1[i] = NAN;
  } else {  /* c = J_a' q_a' */
    mv(ctl->J_a_dot, qd_a, t1);
  }
  for (int i = 0; i < 3; i++) {
    double v = -P->kdf[i]*F_dot_meas[i] - P->kpf[i]*s->F_meas[i];
    x_acc[i] = v / P->controller_kpp[i] + s->a_ff[i] - t1[i];
  }
  if (solve3(ctl->J_a, x_acc, y)) {
    mv(ctl->H_a, y, t1);
    mtv(ctl->J_a, s->F_meas, t2);
    for (int i = 0; i < 3; i++) s->tau_a[i] = t1[i] + t2[i] + ctl->C_a[i];
  } else {
    for (int i = 0; i < 3; i++) s->tau_a[i] = NAN;
  }
  s->det = det3(ctl->J_a) * P->det_scale;
  s->sat_b = clip3(s->tau_b, P->limit_b);
  s->sat_a = clip3(s->tau_a, P->limit_a);
}

/* divergence.check: the divergence code of this step's state, 0 if none */
int check(const mjModel* m, const mjData* d, tm_run* r, const step_t* s) {
  const tm_params* P = &r->par;
  double vel = 0.0, qsum = 0.0;
  for (int i = 0; i < m->nv; i++) {
    double v = fabs(d->qvel[i]);
    if (v > vel || v != v) vel = v;
    if (vel != vel) break;
  }
  for (int i = 0; i < m->nq; i++) qsum += d->qpos[i];
  double force = nanmax_abs3(s->plant.F);
  int code = 0;
  double value = 0.0;
  if (!(vel <= P->vmax && isfinite(qsum))) {
    if (isfinite(vel) && isfinite(qsum)) { code = TM_VELOCITY; value = vel; }
    else code = TM_NON_FINITE;
  } else if (!(force <= P->fmax)) {
    code = TM_FORCE; value = force;
  } else if (fabs(s->det) < P->det_tol || s->det * r->st.det0 < 0) {
    code = fabs(s->det) < P->det_tol ? TM_NEAR_SINGULAR : TM_CROSSED; value = s->det;
  } else if (!isfinite(s->tau_b[0] + s->tau_b[1] + s->tau_b[2])) {
    code = TM_BAD_TORQUE; value = 1.0;  /* the leader's law (a follower law may pass its torque on) */
  } else if (!isfinite(s->tau_a[0] + s->tau_a[1] + s->tau_a[2])) {
    code = TM_BAD_TORQUE; value = 2.0;  /* the follower's law */
  }
  if (code) { r->res.code = code; r->res.value = value; }
  return code;
}
