// gradfield: MuJoCo sensor plugin for newtonmeters (3-axis accelerometers) in the
// Earth's gravity-gradient field.
//
// Each sensor of this plugin sits on a site and outputs the specific force at the
// site, in the site's axes:
//
//     f = a_rel(r) - g_O(t) - T_I(t) (r - O)
//
// MuJoCo's world frame I is inertial and translates with the point O fixed on the
// Earth; the geographic frame J (ENU at O) coincides with I at t = 0 and turns at the
// Earth rate u (constant, u_I = u_J). g_O is normal gravity at O (gravitation plus
// centrifugal), T the gradient of the gravitational potential, both given in J by the
// configuration and rotated into I at the simulation time. MuJoCo's own uniform
// gravity (used for dynamics) is removed from its accelerations, so a_rel is the
// kinematic acceleration whatever `option/gravity` says.
//
// Configuration (numbers separated by blanks; SI units; J = ENU components):
//   tensor      6 values: T_ee T_nn T_uu T_en T_eu T_nu [s^-2] (normal field + anomaly)
//   gravity     3 values: g_O in J [m/s^2], e.g. "0 0 -9.81"
//   earth_rate  3 values: u_J [rad/s], e.g. "0 5.0e-5 5.3e-5"
//   origin      3 values: O in world coordinates [m] (default "0 0 0"): the fixed
//               point where g_O and T are given (a pivot's rest point). A site on a
//               carriage that moves O reads the field at its true position r,
//               g_O + T_I (r - origin): the gradient acts over the carriage's travel
//               (~3e-6 m/s^2 per metre); the tensor's own change over it is neglected.
// Several sensors may share one instance (MJCF <instance>); each reads its own site.

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

#ifndef GRADFIELD_MUJOCO_VERSION
#error "GRADFIELD_MUJOCO_VERSION must be defined by the build"
#endif

#define NAME "gradnav.gradfield"

static const char* kAttributes[] = {"tensor", "gravity", "earth_rate", "origin"};

typedef struct {
  mjtNum T[9];      // T_J, row-major, symmetric
  mjtNum g[3];      // g_O in J
  mjtNum u[3];      // Earth rate in J (= in I)
  mjtNum origin[3]; // O in world
} Field;

// Stored in plugin_data; one per instance.
static Field* field_of(const mjData* d, int instance) {
  return (Field*)d->plugin_data[instance];
}

// Parse exactly n numbers from attribute `key`; empty -> defaults; anything else is a
// configuration error that names the attribute.
static void parse_numbers(const mjModel* m, int instance, const char* key, int n,
                          mjtNum* out, int required) {
  const char* text = mj_getPluginConfig(m, instance, key);
  if (!text || !text[0]) {
    if (required) {
      mju_error(NAME ": config '%s' is required (%d numbers)", key, n);
    }
    return;
  }
  const char* p = text;
  for (int i = 0; i < n; i++) {
    char* end = NULL;
    errno = 0;
    double v = strtod(p, &end);
    if (end == p || errno == ERANGE || !isfinite(v)) {
      mju_error(NAME ": config '%s' must hold %d finite numbers, got '%s'", key, n, text);
    }
    out[i] = v;
    p = end;
  }
  while (*p == ' ' || *p == '\t' || *p == '\n' || *p == ',') p++;
  if (*p) {
    mju_error(NAME ": config '%s' must hold exactly %d numbers, got '%s'", key, n, text);
  }
}

static int gf_nstate(const mjModel* m, int instance) {
  (void)m; (void)instance;
  return 0;
}

static int gf_nsensordata(const mjModel* m, int instance, int sensor_id) {
  (void)m; (void)instance; (void)sensor_id;
  return 3;
}

static int gf_init(const mjModel* m, mjData* d, int instance) {
  Field* f = (Field*)calloc(1, sizeof(Field));
  if (!f) return -1;
  mjtNum t6[6];
  parse_numbers(m, instance, "tensor", 6, t6, 1);
  parse_numbers(m, instance, "gravity", 3, f->g, 1);
  parse_numbers(m, instance, "earth_rate", 3, f->u, 1);
  parse_numbers(m, instance, "origin", 3, f->origin, 0);
  const int idx[9] = {0, 3, 4, 3, 1, 5, 4, 5, 2};
  for (int i = 0; i < 9; i++) f->T[i] = t6[idx[i]];
  for (int j = 0; j < m->nsensor; j++) {
    if (m->sensor_type[j] == mjSENS_PLUGIN && m->sensor_plugin[j] == instance &&
        m->sensor_objtype[j] != mjOBJ_SITE) {
      free(f);
      mju_error(NAME ": sensor %d must be attached to a site (objtype=\"site\")", j);
    }
  }
  d->plugin_data[instance] = (uintptr_t)f;
  return 0;
}

static void gf_destroy(mjData* d, int instance) {
  free((void*)d->plugin_data[instance]);
  d->plugin_data[instance] = 0;
}

static void gf_copy(mjData* dest, const mjModel* m, const mjData* src, int instance) {
  (void)m;
  Field* f = (Field*)malloc(sizeof(Field));
  memcpy(f, field_of(src, instance), sizeof(Field));
  dest->plugin_data[instance] = (uintptr_t)f;
}

static void gf_reset(const mjModel* m, mjtNum* plugin_state, void* plugin_data,
                     int instance) {
  (void)m; (void)plugin_state; (void)plugin_data; (void)instance;
}

// R = rotation by |u| t about u (mat_IJ at time t), row-major.
static void earth_rotation(const mjtNum u[3], mjtNum t, mjtNum R[9]) {
  mjtNum rate = mju_norm3(u);
  if (rate == 0) {
    mju_eye(R, 3);
    return;
  }
  mjtNum axis[3] = {u[0] / rate, u[1] / rate, u[2] / rate};
  mjtNum quat[4];
  mju_axisAngle2Quat(quat, axis, rate * t);
  mju_quat2Mat(R, quat);
}

static void gf_compute(const mjModel* m, mjData* d, int instance, int capability_bit) {
  (void)capability_bit;
  const Field* f = field_of(d, instance);
  mjtNum R[9], RT[9], TI[9], gI[3];
  earth_rotation(f->u, d->time, R);
  // T_I = R T_J R'
  mju_mulMatMat(RT, R, f->T, 3, 3, 3);
  mju_mulMatMatT(TI, RT, R, 3, 3, 3);
  mju_mulMatVec3(gI, R, f->g);

  for (int j = 0; j < m->nsensor; j++) {
    if (m->sensor_type[j] != mjSENS_PLUGIN || m->sensor_plugin[j] != instance) continue;
    int site = m->sensor_objid[j];
    mjtNum acc[6];
    // World-oriented classical acceleration of the site point, minus MuJoCo gravity.
    mj_objectAcceleration(m, d, mjOBJ_SITE, site, acc, 0);
    const mjtNum* x = d->site_xpos + 3 * site;
    mjtNum dr[3] = {x[0] - f->origin[0], x[1] - f->origin[1], x[2] - f->origin[2]};
    mjtNum Tdr[3];
    mju_mulMatVec3(Tdr, TI, dr);
    mjtNum fw[3];
    for (int i = 0; i < 3; i++) {
      fw[i] = acc[3 + i] + m->opt.gravity[i] - gI[i] - Tdr[i];
    }
    // Into the site's axes: f_site = xmat' f_world.
    mju_mulMatTVec3(d->sensordata + m->sensor_adr[j], d->site_xmat + 9 * site, fw);
  }
}

// Returns the MuJoCo version this library was compiled against (for diagnostics).
const char* gradfield_mujoco_version(void) { return GRADFIELD_MUJOCO_VERSION; }

mjPLUGIN_LIB_INIT(gradfield) {
  mjpPlugin plugin;
  mjp_defaultPlugin(&plugin);
  plugin.name = NAME;
  plugin.capabilityflags |= mjPLUGIN_SENSOR;
  plugin.nattribute = sizeof(kAttributes) / sizeof(kAttributes[0]);
  plugin.attributes = kAttributes;
  plugin.needstage = mjSTAGE_ACC;
  plugin.nstate = gf_nstate;
  plugin.nsensordata = gf_nsensordata;
  plugin.init = gf_init;
  plugin.destroy = gf_destroy;
  plugin.copy = gf_copy;
  plugin.reset = gf_reset;
  plugin.compute = gf_compute;
  mjp_registerPlugin(&plugin);
}
