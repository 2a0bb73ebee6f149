/*
 * millsim.h — public API of the millsim DEM core (library millsim_core).
 *
 * The core simulates the grinding media of a laboratory ball mill with the
 * discrete element method (Hertz–Mindlin no-slip contacts, velocity Verlet)
 * and reduces the run to the stressing conditions of the Emax paper
 * (Burmeister et al., Processes 2022, 10, 692): collision frequency, mean
 * normal and total stressing energy (Eqs. 4, 8), power (Eqs. 5–7), the
 * stressing-energy spectrum and the energy balance.
 *
 * The core knows nothing of HTTP, SQL or JSON. Callers (the `millsim`
 * command, the `millsimd` workers) fill a struct ms_spec, resolve it with
 * ms_spec_resolve() (defaults + validation, the single place where ranges
 * are checked), prepare it once with ms_prepare() (everything a run
 * derives from the spec) and run the setup with ms_run().
 *
 * Units: SI inside the core; the spec keeps the user-facing units its field
 * names carry (rpm, mm, mL), exactly as the JSON contract
 * (docs/job-spec.md#fields).
 *
 * Thread-safety: every function is reentrant; a struct ms_spec / ms_result
 * belongs to its caller; a struct ms_setup is read-only once prepared. ms_run()
 * may use OpenMP threads internally.
 */
#ifndef MILLSIM_H
#define MILLSIM_H

#include <stddef.h>
#include <stdint.h>

#define MS_VERSION "0.1.0"

typedef enum ms_err {
    MS_OK = 0,
    MS_EINVAL,     /* a spec field is out of range: message names it */
    MS_ENOMEM,     /* allocation failed */
    MS_ECANCELLED, /* the progress callback asked to stop */
    MS_EPLACE,     /* media could not be placed without overlap */
    MS_EUNSTABLE   /* the simulation blew up (NaN or media left the jar) */
} ms_err;

const char *ms_strerror(ms_err err);

#define MS_MUST_CHECK __attribute__((warn_unused_result))

/* Largest media count a spec may ask for. */
#define MS_MAX_MEDIA 200000

/* Largest output.collisions.max_events a spec may ask for. */
#define MS_MAX_COLLISION_EVENTS 1000000000L

/* Largest name of a mill ("emax", "planetary"), including the NUL. */
#define MS_NAME_MAX 16

enum ms_shape {
    MS_SHAPE_CYLINDER = 0, /* circular section, flat lids */
    MS_SHAPE_OVAL = 1,     /* stadium section (two half circles joined by
                              straight flanks), flat lids */
    MS_SHAPE_MESH = 2      /* a closed triangle mesh (docs/meshes.md) */
};

/* How the wall contacts of a mesh chamber are counted (docs/meshes.md). */
enum ms_mesh_contacts {
    MS_MESH_MERGED = 0,      /* one contact per smooth patch touched */
    MS_MESH_PER_TRIANGLE = 1 /* one per triangle touched (EDEM's counting) */
};

struct ms_mesh; /* include/millsim/dem/mesh.h */

/*
 * Chamber (jar) geometry. The jar axis is the z axis of the jar frame; the
 * section lies in its x–y plane (oval: long axis along x).
 * Fields not given are NAN before ms_spec_resolve(), which derives them:
 *   cylinder: two of {volume_ml, diameter_mm, length_mm}
 *   oval:     width_mm and length_mm (section) plus one of
 *             {volume_ml, depth_mm}
 *   mesh:     mesh_sha256 and the mesh itself (borrowed, see below); the
 *             volume comes from the mesh, the sizes stay NAN
 * After resolution every field is set (volume consistent with the sizes).
 */
struct ms_chamber {
    enum ms_shape shape;
    double volume_ml;
    double diameter_mm; /* cylinder: inner diameter */
    double length_mm;   /* cylinder: inner length along the axis;
                           oval: overall length of the section (along x) */
    double width_mm;    /* oval: width of the section (along y) */
    double depth_mm;    /* oval: inner depth along the jar axis */
    double mass_kg;     /* chamber mass for Eq. 4; 0 = infinite (default) */
    /* shape mesh (docs/meshes.md#the-spec): */
    char mesh_sha256[65];  /* the mesh file's SHA-256, lowercase hex */
    double mesh_scale;     /* file units -> metres; NAN = 0.001 (mm) */
    int mesh_axis;         /* the file's axis that is the jar axis: 0 x,
                              1 y, 2 z (default) */
    double mesh_center[3]; /* the jar centre in file units; NAN = the
                              centre of the bounding box */
    enum ms_mesh_contacts mesh_contacts;
    /* The triangles of mesh_sha256, borrowed from the caller (never
     * encoded: the hash names them); must outlive every use of the spec
     * and have been made by ms_mesh_build(). */
    const struct ms_mesh *mesh;
};

struct ms_material {
    double density_kg_m3;
    double shear_modulus_pa;
    double poisson_ratio;
};

struct ms_contact {
    double restitution;      /* e, media–media and media–wall */
    double static_friction;  /* mu_s (Coulomb cap) */
    double rolling_friction; /* mu_r (EDEM type A, R = contact distance) */
};

struct ms_time {
    double settle_s;          /* media fall under gravity, jar at rest */
    double warmup_s;          /* mill running, nothing measured */
    double measure_s;         /* measurement window */
    double timestep_fraction; /* dt = fraction * Rayleigh step (Eq. 2) */
};

/*
 * A job spec (docs/job-spec.md#fields).
 * Initialise with ms_spec_defaults(), override
 * what the user gave, then call ms_spec_resolve().
 * "Not given" for a double is NAN, for media_count 0.
 */
struct ms_spec {
    char mill[MS_NAME_MAX];
    double speed_rpm;
    double media_diameter_mm;
    double filling_ratio; /* NAN when media_count is given */
    int media_count;      /* 0 = from filling_ratio via Eq. 3 */
    double speed_ratio;   /* planetary: jar speed relative to the disc;
                             NAN for mills without a jar spin */
    double sun_radius_mm; /* planetary: sun radius; emax: radius of the
                             circular path of the jar centre */
    struct ms_chamber chamber;
    double gravity_m_s2[3]; /* in the mill frame */
    struct ms_material material;
    struct ms_contact contact;
    struct ms_time time;
    uint64_t seed;
    /* What the job writes besides its result (docs/frames.md). Not
     * physics: ms_run() ignores it; the caller acts on it. */
    struct {
        int frames;                 /* 1: write frames */
        double frames_every_s;      /* simulated seconds between frames */
        int collisions;             /* 1: log collision events
                                       (docs/collisions.md) */
        long collisions_max_events; /* log at most this many (0: the
                                       caller's own bound) */
    } output;
};

/*
 * Fill *spec with the defaults of the named mill; fields that a user may
 * derive (chamber sizes, media count) are left "not given". Returns
 * MS_EINVAL (and a message) for an unknown mill.
 */
MS_MUST_CHECK ms_err ms_spec_defaults(struct ms_spec *spec, const char *mill,
                                      char *msg, size_t msglen);

/*
 * Validate every field and fill in what is derived (chamber sizes, media
 * count by Eq. 3, defaults for NAN fields). On error returns MS_EINVAL and
 * writes one line "field: problem (allowed range)" into msg, with the field
 * named by its JSON path (e.g. "contact.restitution"). On success the spec
 * is complete and canonical: resolving it again changes nothing.
 */
MS_MUST_CHECK ms_err ms_spec_resolve(struct ms_spec *spec, char *msg,
                                     size_t msglen);

/* Names of the registered mills, NULL-terminated (static storage). */
const char *const *ms_mill_names(void);

/* Eq. 3 with bulk porosity 0.41: N = round(phi V (1-eps) / (pi d^3 / 6)). */
int ms_media_from_filling(double filling_ratio, double volume_ml,
                          double media_diameter_mm);

/* Rayleigh time step, Emax paper Eq. 2 (seconds). */
double ms_rayleigh_step(double radius_m, double density, double shear_modulus,
                        double poisson);

/* Seconds of CLOCK_MONOTONIC: the one clock every layer times with. */
double ms_mono_s(void);

/* Work of a resolved spec in particle-steps: media_count times the number
 * of steps ms_run() takes (settling + warm-up + window, each rounded to
 * whole time steps, the window at least one), exactly. */
double ms_spec_particle_steps(const struct ms_spec *spec);

/* ---------------------------------------------------------------- result */

#define MS_SPECTRUM_BINS 60 /* 5 per decade from 1e-12 J to 1 J */

struct ms_by_contact {
    double collision_frequency_hz;
    double normal_mean_j;
    double power_normal_w;
    /* The spectrum of this contact class alone (same bins as the result's
     * bin_edges_j): spectrum.media_media / spectrum.media_wall in JSON.
     * The two add up to the result's collisions_per_s, bin by bin. */
    double collisions_per_s[MS_SPECTRUM_BINS];
};

/*
 * A reason a physicist would distrust a result (docs/job-spec.md#warnings):
 * a fixed code and one sentence with the numbers behind it. Set by
 * ms_quality_check() at the end of ms_run().
 */
#define MS_WARNINGS_MAX       8
#define MS_WARNING_CODE_LEN   32
#define MS_WARNING_DETAIL_LEN 224

struct ms_warning {
    char code[MS_WARNING_CODE_LEN];     /* "energy_balance", ... */
    char detail[MS_WARNING_DETAIL_LEN]; /* why, with the numbers */
};

/* The result contract (docs/job-spec.md#the-result-object); names mirror
 * the JSON fields. */
struct ms_result {
    int media_count;
    double timestep_s;
    double collision_frequency_hz;
    double se_normal_mean_j;        /* stressing_energy_j.normal_mean (Eq. 4) */
    double se_total_mean_j;         /* stressing_energy_j.total_mean (Eq. 8) */
    double event_dissipated_mean_j; /* energy dissipated per completed
                                       collision event, mean */
    double power_normal_w;          /* Eq. 5 */
    double power_total_w;           /* dissipation rate */
    double power_drive_w;           /* work of the moving walls per second */
    struct {
        double collision_frequency_hz;
        double normal_mean;
        double power_total;
        double power_normal;
        double power_drive;
    } stderr_; /* batch means over the window */
    struct ms_by_contact media_media, media_wall;
    double bin_edges_j[MS_SPECTRUM_BINS + 1];
    double collisions_per_s[MS_SPECTRUM_BINS];
    struct {
        double drive_j;
        double dissipated_j;
        double kinetic_change_j;
        double potential_change_j; /* gravity */
        double elastic_change_j;   /* energy stored in contact springs */
        double residual_rel; /* |drive - diss - dKE - dPE - dEl| / drive */
    } energy_balance;
    struct {
        double wall_s;
        uint64_t steps;
        double particle_steps_per_s;
        int threads;
        int simd; /* the pair law path used: MS_SIMD_SCALAR or _AVX2 */
    } performance;
    double measured_s; /* length of the measurement window */
    int batches;       /* number of batches for the standard errors */
    int n_warnings;    /* entries of warnings[] in use */
    struct ms_warning warnings[MS_WARNINGS_MAX];
};

/* Thresholds of ms_quality_check(); each one's reason is in core/dem/quality.c
 * and docs/job-spec.md#warnings. */
#define MS_QUALITY_RESIDUAL_MAX          0.02 /* energy_balance */
#define MS_QUALITY_MIN_REVOLUTIONS       5.0  /* short_window */
#define MS_QUALITY_TIMESTEP_FRACTION_MAX 0.3  /* large_timestep */

/*
 * Judge a finished result against the resolved spec it came from and set
 * res->warnings (replacing any there): energy_balance, short_window,
 * few_collisions, large_timestep, in that order. Reads only the spec's
 * speed_rpm and time.timestep_fraction and the result's own numbers, so
 * it can judge a result read back from JSON as well.
 */
void ms_quality_check(const struct ms_spec *spec, struct ms_result *res);

/* Progress: fraction of the whole job done (0..1). Return nonzero to
 * cancel; ms_run() then returns MS_ECANCELLED within a few milliseconds. */
typedef int (*ms_progress_fn)(void *ctx, double fraction);

/* The phase a frame belongs to: the one that runs from that step on
 * (MS_PHASE_END: the last step of the job). */
enum ms_phase {
    MS_PHASE_SETTLE = 0,  /* media fall, jar at rest */
    MS_PHASE_WARMUP = 1,  /* mill running, nothing measured */
    MS_PHASE_MEASURE = 2, /* the measurement window */
    MS_PHASE_END = 3      /* the state the result ends on */
};

/* Rigid pose of the jar: a jar-frame point p is at x = c + Q p in the lab
 * (Q = rot, row-major, orthonormal); wall velocity v + w x (x - c). */
struct ms_pose {
    double c[3];   /* jar centre, lab frame (m) */
    double v[3];   /* velocity of the centre (m/s) */
    double rot[9]; /* jar -> lab rotation */
    double w[3];   /* angular velocity of the jar, lab (rad/s) */
};

/*
 * A read-only snapshot of the state between two steps, for output. The
 * arrays belong to the engine and are valid only during the callback;
 * medium i of the arrays has the stable id id[i] (0..n-1, its index at
 * placement: the engine renumbers media, so array order changes between
 * frames while ids do not). Vectors are 3n, lab frame, SI units.
 */
struct ms_frame {
    long index;      /* 0, 1, 2, ... in the order of the calls */
    long step;       /* steps done since the start of settling */
    double t_s;      /* simulated time since the start of settling */
    double mill_t_s; /* mill clock: t_s - settle time (< 0 settling) */
    enum ms_phase phase;
    int n;                  /* media */
    const int *id;          /* n */
    const double *radius_m; /* n */
    const double *x;        /* centres (m) */
    const double *v;        /* velocities (m/s) */
    const double *w;        /* angular velocities (rad/s) */
    const double *f;        /* total force (contacts + gravity, N) */
    struct ms_pose jar;     /* jar pose at t_s */
};

/* The wall of a media–wall collision (MS_WALL_NONE: media–media). */
enum ms_wall {
    MS_WALL_NONE = 0,
    MS_WALL_SIDE = 1,   /* the mantle (cylinder or oval section) */
    MS_WALL_TOP = 2,    /* the lid at jar z = +depth/2 */
    MS_WALL_BOTTOM = 3, /* the lid at jar z = -depth/2 */
    MS_WALL_MESH = 4    /* a triangle of a mesh chamber (docs/meshes.md) */
};

/*
 * One collision event of the measurement window (docs/collisions.md): a
 * contact that began while the result was being measured, reported when it
 * ends (or, ended = 0, when the run ends with it still touching). These
 * are exactly the events the result counts: their number / measured_s is
 * collision_frequency_hz, their se_normal_j sum / measured_s is
 * power_normal_w. SI units, lab frame, times since the start of settling
 * (the t_s of a frame).
 */
struct ms_collision {
    double t_start_s; /* force pass of the first touch */
    double t_end_s;   /* first force pass without overlap (or the end) */
    int i;            /* stable id of the medium (as ms_frame.id) */
    int j;            /* stable id of the partner; -1: a wall */
    enum ms_wall wall;
    int ended;               /* 1: the contact ended; 0: open at the end */
    double se_normal_j;      /* Eq. 4 of the first touch: the result's SE_n */
    double se_total_j;       /* energy dissipated over the contact */
    double v_normal_m_s;     /* relative normal velocity at first touch
                                (> 0 approaching) */
    double v_tangential_m_s; /* |relative tangential velocity| then */
    double f_normal_peak_n;  /* largest normal force of the contact */
    double contact_m[3];     /* contact point at first touch (lab, m) */
};

/*
 * An output of a run (docs/frames.md, docs/collisions.md): any number of
 * them per run (ms_run_opts.sinks), each with its own ctx. Every member
 * may be NULL. ms_run() calls, in the order of the sinks array:
 *   begin(ctx, spec)     once, with the resolved spec of the setup, before
 *                        placement; nonzero stops the run (MS_ECANCELLED);
 *   frame(ctx, frame)    between steps (never inside the force loop) at
 *                        step 0, every max(1, round(frame_every_s / dt))
 *                        steps, and at the first step of each phase and
 *                        the last step of the job (each step at most once);
 *                        the frame is valid during the call;
 *   events(ctx, ev, n)   every collision event the result counts, in
 *                        batches between steps, once its contact ends, and
 *                        those still open when the window closes (ended =
 *                        0); valid during the call;
 *   end(ctx, rc)         once, with the outcome of the run, for every sink
 *                        whose begin was called (or that has none), also
 *                        when the run failed: the place to commit or drop
 *                        the output.
 * A nonzero return of frame or events stops the run (MS_ECANCELLED; the
 * sink knows why). Outputs never change the result: the steps are the
 * same. Without a frame member anywhere, no frame costs anything; without
 * an events member, the force loop runs the code it runs without a log.
 */
struct ms_sink {
    int (*begin)(void *ctx, const struct ms_spec *spec);
    int (*frame)(void *ctx, const struct ms_frame *frame);
    int (*events)(void *ctx, const struct ms_collision *ev, size_t n);
    void (*end)(void *ctx, ms_err rc);
    void *ctx;
};

/*
 * Threads of a run. ms_run_opts.threads > 0 is what the user asked for;
 * MS_THREADS_AUTO chooses from the charge: one thread below
 * MS_THREADS_MIN_MEDIA media (where a second one does not pay: measured,
 * docs/validation.md#threads), above it one per MS_THREADS_MIN_MEDIA / 2
 * media up to the cores this process may use. The count is the engine's
 * block count, so it fixes the result (same seed, same count, same
 * result); how many threads actually share the blocks is chosen while it
 * runs (one when a second does not pay), and changes no result. A count
 * above the idle cores at the start of the run adds the warning
 * threads_oversubscribed to the result.
 */
#define MS_THREADS_AUTO      (-1)
#define MS_THREADS_MIN_MEDIA 2000

/* The count MS_THREADS_AUTO resolves to for a charge of media_count. */
int ms_threads_auto(int media_count);

/* The path of the media–media pair law (docs/validation.md, "The
 * vectorised pair law"): both give the same result bit for bit, only the
 * speed differs. AUTO: the environment's MILLSIM_SIMD (auto | scalar |
 * avx2; unset or empty: auto), and auto is AVX2 where the CPU has it
 * (the faster path), else scalar. Any other value of MILLSIM_SIMD, or of
 * ms_run_opts.simd, makes ms_run fail with MS_EINVAL naming it. AVX2 needs a
 * CPU with it; without, the run takes scalar (same result; performance.simd
 * says). */
enum ms_simd { MS_SIMD_AUTO = 0, MS_SIMD_SCALAR = 1, MS_SIMD_AVX2 = 2 };

/* The path called name ("auto", "scalar" or "avx2"), or -1. */
int ms_simd_from_name(const char *name);
/* The name of path simd ("auto", "scalar" or "avx2"), or NULL. */
const char *ms_simd_name(int simd);

/* 1 if a run asking for path simd (MS_SIMD_SCALAR or MS_SIMD_AVX2) gets
 * it on this machine, else 0 (AVX2: the CPU and the build have it). */
int ms_simd_available(int simd);

struct ms_run_opts {
    int threads; /* worker threads (blocks) of the force loop; 0 or less
                    than -1: 1; MS_THREADS_AUTO: ms_threads_auto */
    int simd;    /* enum ms_simd (MS_EINVAL if none); AVX2 falls
                    back to scalar on a CPU without it */
    ms_progress_fn progress; /* may be NULL */
    void *progress_ctx;
    double progress_interval_s;  /* wall-clock seconds between calls;
                                    0 = every 0.05 s */
    const struct ms_sink *sinks; /* n_sinks outputs (struct ms_sink) */
    size_t n_sinks;
    /* Simulated seconds between frames when a sink has a frame member:
     * finite and > 0 (MS_EINVAL otherwise). */
    double frame_every_s;
};

/* Frames a run of this spec makes at frame_every_s (resolved spec; 0 for
 * an invalid interval), to check an output quota before running. */
long ms_spec_frame_count(const struct ms_spec *spec, double frame_every_s);

/*
 * Everything a run derives from its resolved spec, built once: the SI
 * constants and the step plan, the chamber geometry (for a mesh chamber
 * its grid), the lattice sites of the placement, the mill's motion
 * constants. Opaque; read-only once made, so one setup may be run any
 * number of times, also from several threads at once.
 */
struct ms_setup;

/*
 * Prepare a resolved spec (ms_spec_resolve; the spec is copied, a mesh
 * stays borrowed). This is where a spec's charge is found to fit: media
 * that the placement lattice cannot hold, and a mesh the grid cannot
 * index, give NULL with *err = MS_EINVAL and "field: problem" in msg (as
 * ms_spec_resolve's); MS_ENOMEM. The doors call it once per job: at
 * submit time to refuse what would not run, and before the run.
 */
MS_MUST_CHECK struct ms_setup *
ms_prepare(const struct ms_spec *spec, ms_err *err, char *msg, size_t msglen);
void ms_setup_free(struct ms_setup *setup); /* NULL-safe */

/* The resolved spec the setup was made from. */
const struct ms_spec *ms_setup_spec(const struct ms_setup *setup);

/*
 * Run a setup; reads only the setup, never the spec again. Deterministic:
 * with threads == 1 the same setup gives the same result bit for bit
 * (performance block apart), however often it runs.
 */
MS_MUST_CHECK ms_err ms_run(const struct ms_setup *setup,
                            const struct ms_run_opts *opts,
                            struct ms_result *out, char *msg, size_t msglen);

/* ms_spec_resolve (of a copy) + ms_prepare + ms_run + ms_setup_free, for
 * a caller that runs a spec once (the benchmark, the fit runs, the
 * physics tests). The doors do not use it: they resolve when they decode
 * and run through job_run (include/millsim/job/job_run.h). */
MS_MUST_CHECK ms_err ms_run_spec(const struct ms_spec *spec,
                                 const struct ms_run_opts *opts,
                                 struct ms_result *out, char *msg,
                                 size_t msglen);

#endif /* MILLSIM_H */
