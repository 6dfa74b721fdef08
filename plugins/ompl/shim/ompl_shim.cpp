// C shim between the metatamp OMPL plugin (Rust) and OMPL 1.5 (C++).
//
// Why a shim: OMPL has no C API and no Rust bindings. This file exposes a
// small `extern "C"` surface (the `mt_*` functions, mirrored in src/ffi.rs)
// and keeps every C++ concern on this side:
// - No C++ exception crosses into Rust: every entry point catches all.
// - Validity comes only from the core's callbacks: a StateValidityChecker
//   calling `is_valid` and a MotionValidator calling `check_motion`, so paths
//   meet exactly the standard the native planner's paths meet (OMPL's own
//   DiscreteMotionValidator would check at its own resolution instead).
// - Reproducibility: OMPL seeds every `ompl::RNG` from one process-wide seed
//   generator, so two planners built in one process normally get different
//   streams. Here each planner instance owns a seed stream (SplitMix64 of its
//   seed) and reseeds, with `RNG::setLocalSeed`, every RNG that influences its
//   paths and that OMPL lets a subclass reach: the planner's `rng_`, the state
//   samplers (through a sampler allocator), the path simplifier's `rng_`, and
//   the random projection used by projection-based planners (computed here).
//   RNGs OMPL keeps private (KPIECE's Discretization, GNAT's pivots, which
//   STRIDE samples from) are reached by reseeding the process-wide generator
//   from the planner's stream right before OMPL constructs them, under a lock
//   (`reseed_global`). PRM and PRMstar stay timing-dependent: they look for
//   a solution from a helper thread.
// - OMPL's console output goes through an OutputHandler that forwards to a
//   Rust callback (the `log` crate), never to stdout.

#include <ompl/base/MotionValidator.h>
#include <ompl/base/Planner.h>
#include <ompl/base/PlannerTerminationCondition.h>
#include <ompl/base/ProblemDefinition.h>
#include <ompl/base/ProjectionEvaluator.h>
#include <ompl/base/SpaceInformation.h>
#include <ompl/base/StateValidityChecker.h>
#include <ompl/base/objectives/PathLengthOptimizationObjective.h>
#include <ompl/base/spaces/RealVectorStateProjections.h>
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/config.h>
#include <ompl/geometric/PathGeometric.h>
#include <ompl/geometric/PathSimplifier.h>
#include <ompl/geometric/planners/est/BiEST.h>
#include <ompl/geometric/planners/est/EST.h>
#include <ompl/geometric/planners/est/ProjEST.h>
#include <ompl/geometric/planners/kpiece/BKPIECE1.h>
#include <ompl/geometric/planners/kpiece/KPIECE1.h>
#include <ompl/geometric/planners/kpiece/LBKPIECE1.h>
#include <ompl/geometric/planners/prm/LazyPRM.h>
#include <ompl/geometric/planners/prm/LazyPRMstar.h>
#include <ompl/geometric/planners/prm/PRM.h>
#include <ompl/geometric/planners/prm/PRMstar.h>
#include <ompl/geometric/planners/rrt/BiTRRT.h>
#include <ompl/geometric/planners/rrt/LazyRRT.h>
#include <ompl/geometric/planners/rrt/RRT.h>
#include <ompl/geometric/planners/rrt/RRTConnect.h>
#include <ompl/geometric/planners/rrt/RRTstar.h>
#include <ompl/geometric/planners/rrt/TRRT.h>
#include <ompl/geometric/planners/sbl/SBL.h>
#include <ompl/geometric/planners/stride/STRIDE.h>
#include <ompl/util/Console.h>
#include <ompl/util/RandomNumbers.h>

#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <functional>
#include <limits>
#include <memory>
#include <mutex>
#include <random>
#include <string>
#include <vector>

namespace ob = ompl::base;
namespace og = ompl::geometric;

extern "C" {
// Callback results, as CB_INVALID / CB_VALID / CB_ERROR in metatamp-plugin-api.
typedef uint8_t (*mt_is_valid_fn)(void *ctx, const double *q);
typedef uint8_t (*mt_check_motion_fn)(void *ctx, const double *a, const double *b);
typedef void (*mt_log_fn)(int level, const char *msg, const char *file, int line);
typedef void (*mt_str_sink)(void *ctx, const char *s);
typedef void (*mt_path_sink)(void *ctx, const double *q);

struct mt_callbacks
{
    void *ctx;
    mt_is_valid_fn is_valid;
    mt_check_motion_fn check_motion;
    // Null, or the bytes of a Rust `AtomicBool` (same layout as `bool`),
    // read with an atomic load.
    const uint8_t *stop_flag;
};

struct mt_space
{
    uint32_t dim;
    const double *lower;
    const double *upper;
    double resolution;
};

struct mt_attempt
{
    double time_s;            // <= 0: no time limit for this attempt
    uint64_t max_iterations;  // 0: no limit
    uint8_t simplify;
    double simplify_time_s;
};

// Outcome codes of one attempt (src/ffi.rs: AttemptStatus).
enum
{
    MT_EXACT = 0,
    MT_APPROXIMATE = 1,
    MT_NO_SOLUTION = 2,
    MT_INVALID_START = 3,
    MT_INVALID_GOAL = 4,
    MT_CRASH = 5,
    MT_STOPPED = 6,
    MT_CALLBACK_FAILED = 7,
};

struct mt_attempt_result
{
    uint32_t status;
    uint64_t iterations;
};
}

namespace
{
    void write_err(char *err, size_t cap, const std::string &msg)
    {
        if (err == nullptr || cap == 0)
            return;
        size_t n = std::min(msg.size(), cap - 1);
        std::memcpy(err, msg.data(), n);
        err[n] = '\0';
    }

    // ---------------------------------------------------------------- logging

    mt_log_fn g_log = nullptr;
    // The level given to OMPL in mt_ompl_init (written once, before any log).
    ompl::msg::LogLevel g_level = ompl::msg::LOG_INFO;

    // What OMPL says when its seed generator is reseeded after first use.
    // The shim does that on purpose (see `reseed_global`), so the message is
    // demoted to DEBUG. Matched by text rather than by a flag because a
    // process can hold two copies of this shim (the loader may open the same
    // plugin from two paths) sharing one libompl and one output handler.
    const char *const RESEED_MESSAGE = "Random number generation already started";

    class RustOutputHandler : public ompl::msg::OutputHandler
    {
    public:
        void log(const std::string &text, ompl::msg::LogLevel level, const char *filename, int line) override
        {
            if (text.rfind(RESEED_MESSAGE, 0) == 0)
                level = ompl::msg::LOG_DEBUG;
            // Not ompl::msg::getLogLevel(): OMPL holds its console lock here.
            if (g_log != nullptr && level >= g_level)
                g_log(static_cast<int>(level), text.c_str(), filename != nullptr ? filename : "", line);
        }
    };

    // Lives for the whole process: OMPL keeps a raw pointer to it.
    RustOutputHandler g_handler;
    std::once_flag g_init_once;

    // OMPL seeds every `RNG()` from one process-wide generator, and keeps some
    // RNGs private (KPIECE's Discretization, GNAT's pivot selection). To make
    // those reproducible too, the shim reseeds that generator from the
    // planner's stream right before it lets OMPL construct planner parts, and
    // holds this lock meanwhile so that no other planner of this process draws
    // seeds in between. (OMPL allows reseeding after the first draw; it only
    // logs that the result would not be deterministic, which does not apply
    // here since the reseed and the draws are serialised.)
    std::recursive_mutex g_rng_mu;

    void reseed_global(uint32_t seed)
    {
        ompl::RNG::setSeed(seed);
    }

    // ------------------------------------------------------------ seed stream

    // SplitMix64: a planner's seed expands into independent 32-bit seeds for
    // each RNG it owns, in a fixed order.
    struct SeedStream
    {
        uint64_t state = 0;
        uint32_t next()
        {
            uint64_t z = (state += 0x9E3779B97F4A7C15ull);
            z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
            z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
            z ^= z >> 31;
            auto r = static_cast<uint32_t>(z >> 32);
            return r == 0 ? 1u : r;  // OMPL treats seed 0 as "pick one"
        }
    };

    // ------------------------------------------------ callbacks into the core

    // One per planner; the validators keep a pointer to it and `solve`
    // installs that call's callbacks into it.
    struct CallbackSlot
    {
        mt_callbacks cb{};
        unsigned dim = 0;
        double resolution = 0.0;
        // PRM checks its goal from a helper thread: serialise all calls into
        // the core, which expects one caller at a time.
        std::mutex mu;
        std::atomic<bool> failed{false};

        // 0 invalid, 1 valid; a failed callback (2) latches `failed`.
        bool call_valid(const double *q)
        {
            if (failed.load(std::memory_order_relaxed) || cb.is_valid == nullptr)
                return false;
            std::lock_guard<std::mutex> g(mu);
            uint8_t r = cb.is_valid(cb.ctx, q);
            if (r > 1)
                failed.store(true);
            return r == 1;
        }
        bool call_motion(const double *a, const double *b)
        {
            if (failed.load(std::memory_order_relaxed) || cb.check_motion == nullptr)
                return false;
            std::lock_guard<std::mutex> g(mu);
            uint8_t r = cb.check_motion(cb.ctx, a, b);
            if (r > 1)
                failed.store(true);
            return r == 1;
        }
        bool stop_requested() const
        {
            return cb.stop_flag != nullptr && __atomic_load_n(cb.stop_flag, __ATOMIC_RELAXED) != 0;
        }
    };

    const double *values(const ob::State *s)
    {
        return s->as<ob::RealVectorStateSpace::StateType>()->values;
    }

    class CoreValidityChecker : public ob::StateValidityChecker
    {
    public:
        CoreValidityChecker(ob::SpaceInformation *si, CallbackSlot *slot) : ob::StateValidityChecker(si), slot_(slot)
        {
        }
        bool isValid(const ob::State *state) const override
        {
            return slot_->call_valid(values(state));
        }

    private:
        CallbackSlot *slot_;
    };

    // Every edge OMPL accepts has passed the core's `check_motion`.
    class CoreMotionValidator : public ob::MotionValidator
    {
    public:
        CoreMotionValidator(ob::SpaceInformation *si, CallbackSlot *slot)
          : ob::MotionValidator(si), slot_(slot), prev_(slot->dim), cur_(slot->dim)
        {
        }

        bool checkMotion(const ob::State *s1, const ob::State *s2) const override
        {
            bool ok = slot_->call_motion(values(s1), values(s2));
            if (ok)
                ++valid_;
            else
                ++invalid_;
            return ok;
        }

        // The core only answers "is a->b valid"; the last valid state is found
        // by walking sub-segments no longer than the checking resolution, each
        // checked with `check_motion`, so the reported prefix meets the same
        // standard as a whole edge.
        bool checkMotion(const ob::State *s1, const ob::State *s2,
                         std::pair<ob::State *, double> &lastValid) const override
        {
            if (checkMotion(s1, s2))
                return true;
            const double *a = values(s1);
            const double *b = values(s2);
            const unsigned n = slot_->dim;
            double t_valid = 0.0;
            std::lock_guard<std::mutex> g(scratch_mu_);
            std::copy(a, a + n, prev_.begin());
            if (!slot_->failed.load())
            {
                const double d = si_->distance(s1, s2);
                const double res = slot_->resolution > 0.0 ? slot_->resolution : d;
                const auto steps = static_cast<unsigned>(std::max(1.0, std::ceil(d / res)));
                for (unsigned k = 1; k <= steps; ++k)
                {
                    const double t = static_cast<double>(k) / steps;
                    for (unsigned i = 0; i < n; ++i)
                        cur_[i] = a[i] + t * (b[i] - a[i]);
                    if (!slot_->call_motion(prev_.data(), cur_.data()))
                        break;
                    // Never report the full motion valid: the core refused it.
                    if (k == steps)
                        break;
                    prev_.swap(cur_);
                    t_valid = t;
                }
            }
            if (lastValid.first != nullptr)
                std::copy(prev_.begin(), prev_.end(),
                          lastValid.first->as<ob::RealVectorStateSpace::StateType>()->values);
            lastValid.second = t_valid;
            return false;
        }

    private:
        CallbackSlot *slot_;
        mutable std::mutex scratch_mu_;
        mutable std::vector<double> prev_, cur_;
    };

    // ---------------------------------------------------------- seeded parts

    class SeededSampler : public ob::RealVectorStateSampler
    {
    public:
        SeededSampler(const ob::StateSpace *space, uint32_t seed) : ob::RealVectorStateSampler(space)
        {
            rng_.setLocalSeed(seed);
        }
    };

    // A RealVectorStateSpace whose default projection (used by KPIECE, SBL,
    // ProjEST, STRIDE) is drawn from the planner's seed stream, as OMPL's
    // random linear projection would be but reproducibly.
    class SeededSpace : public ob::RealVectorStateSpace
    {
    public:
        SeededSpace(unsigned dim, std::shared_ptr<SeedStream> seeds)
          : ob::RealVectorStateSpace(dim), seeds_(std::move(seeds))
        {
        }

        void registerProjections() override
        {
            const unsigned n = getDimension();
            if (n <= 2)
            {
                // Not OMPL's RealVectorIdentityProjectionEvaluator: in 1.5.2
                // its project() trips an Eigen size assertion.
                ob::ProjectionMatrix::Matrix id = ob::ProjectionMatrix::Matrix::Identity(n, n);
                registerDefaultProjection(std::make_shared<ob::RealVectorLinearProjectionEvaluator>(this, id));
                return;
            }
            const auto p = static_cast<unsigned>(std::max(2.0, std::ceil(std::log(static_cast<double>(n)))));
            std::mt19937 gen(seeds_->next());
            std::normal_distribution<double> gauss(0.0, 1.0);
            ob::ProjectionMatrix::Matrix m(p, n);
            for (unsigned r = 0; r < p; ++r)
            {
                for (unsigned c = 0; c < n; ++c)
                    m(r, c) = gauss(gen);
                // Gram-Schmidt against earlier rows, then normalise.
                for (unsigned q = 0; q < r; ++q)
                    m.row(r) -= m.row(r).dot(m.row(q)) * m.row(q);
                double norm = m.row(r).norm();
                if (norm > 1e-12)
                    m.row(r) /= norm;
            }
            const std::vector<double> diff = getBounds().getDifference();
            for (unsigned c = 0; c < n; ++c)
                if (diff[c] > std::numeric_limits<double>::epsilon())
                    m.col(c) /= diff[c];
            registerDefaultProjection(std::make_shared<ob::RealVectorLinearProjectionEvaluator>(this, m));
        }

    private:
        std::shared_ptr<SeedStream> seeds_;
    };

    class SeededSimplifier : public og::PathSimplifier
    {
    public:
        SeededSimplifier(const ob::SpaceInformationPtr &si, uint32_t seed) : og::PathSimplifier(si)
        {
            rng_.setLocalSeed(seed);
        }
    };

    // Reaches the protected `rng_` of planners that have one.
    template <class P>
    class WithRng : public P
    {
    public:
        using P::P;
        void seedRng(uint32_t seed)
        {
            this->rng_.setLocalSeed(seed);
        }
    };

    // ------------------------------------------------------------- variants

    struct Variant
    {
        const char *name;
        // Optimising planners keep improving until their termination condition
        // unless told that any solution is good enough.
        bool optimizing;
        bool uses_objective;
        std::function<ob::PlannerPtr(const ob::SpaceInformationPtr &, SeedStream &)> make;
    };

    template <class P>
    ob::PlannerPtr make_seeded(const ob::SpaceInformationPtr &si, SeedStream &seeds)
    {
        auto p = std::make_shared<WithRng<P>>(si);
        p->seedRng(seeds.next());
        return p;
    }

    template <class P>
    ob::PlannerPtr make_plain(const ob::SpaceInformationPtr &si, SeedStream &)
    {
        return std::make_shared<P>(si);
    }

    const std::vector<Variant> &variants()
    {
        // RRTConnect first: it is the default variant.
        static const std::vector<Variant> v = {
            {"RRTConnect", false, false, make_seeded<og::RRTConnect>},
            {"RRT", false, false, make_seeded<og::RRT>},
            {"RRTstar", true, true, make_seeded<og::RRTstar>},
            {"BiTRRT", false, false, make_plain<og::BiTRRT>},
            {"TRRT", false, false, make_seeded<og::TRRT>},
            {"LazyRRT", false, false, make_seeded<og::LazyRRT>},
            {"PRM", false, true, make_seeded<og::PRM>},
            {"PRMstar", true, true, make_seeded<og::PRMstar>},
            {"LazyPRM", false, true, make_plain<og::LazyPRM>},
            {"LazyPRMstar", true, true, make_plain<og::LazyPRMstar>},
            {"KPIECE1", false, false, make_seeded<og::KPIECE1>},
            {"BKPIECE1", false, false, make_seeded<og::BKPIECE1>},
            {"LBKPIECE1", false, false, make_seeded<og::LBKPIECE1>},
            {"EST", false, false, make_seeded<og::EST>},
            {"BiEST", false, false, make_seeded<og::BiEST>},
            {"ProjEST", false, false, make_seeded<og::ProjEST>},
            {"SBL", false, false, make_seeded<og::SBL>},
            {"STRIDE", false, false, make_seeded<og::STRIDE>},
        };
        return v;
    }

    const Variant *find_variant(const std::string &name)
    {
        for (const auto &v : variants())
            if (name == v.name)
                return &v;
        return nullptr;
    }

    // A throwaway 2-D space, to query a planner's parameters without a problem.
    ob::PlannerPtr probe_planner(const Variant &v)
    {
        // Its RNGs draw from the process-wide generator: not between another
        // planner's reseed and its draws.
        std::lock_guard<std::recursive_mutex> g(g_rng_mu);
        auto space = std::make_shared<ob::RealVectorStateSpace>(2);
        space->setBounds(0.0, 1.0);
        auto si = std::make_shared<ob::SpaceInformation>(space);
        SeedStream seeds;
        return v.make(si, seeds);
    }
}  // namespace

// ------------------------------------------------------------------ planner

struct mt_planner
{
    const Variant *variant = nullptr;
    uint64_t seed = 0;
    bool optimize = false;
    std::vector<std::pair<std::string, std::string>> params;

    // Built lazily for the space of the first solve; rebuilt when the space's
    // shape or the seed changes.
    bool dirty = true;
    unsigned dim = 0;
    std::vector<double> lower, upper;
    double resolution = 0.0;
    std::shared_ptr<SeedStream> seeds;
    std::unique_ptr<CallbackSlot> slot;
    ob::SpaceInformationPtr si;
    ob::PlannerPtr planner;

    bool matches(const mt_space &s) const
    {
        if (dirty || planner == nullptr || s.dim != dim || s.resolution != resolution)
            return false;
        for (unsigned i = 0; i < dim; ++i)
            if (s.lower[i] != lower[i] || s.upper[i] != upper[i])
                return false;
        return true;
    }

    void build(const mt_space &s)
    {
        planner.reset();
        si.reset();
        dim = s.dim;
        lower.assign(s.lower, s.lower + s.dim);
        upper.assign(s.upper, s.upper + s.dim);
        resolution = s.resolution;
        seeds = std::make_shared<SeedStream>();
        seeds->state = seed;
        slot = std::make_unique<CallbackSlot>();
        slot->dim = dim;
        slot->resolution = resolution;

        std::lock_guard<std::recursive_mutex> rng_lock(g_rng_mu);
        reseed_global(seeds->next());
        auto space = std::make_shared<SeededSpace>(dim, seeds);
        ob::RealVectorBounds bounds(dim);
        for (unsigned i = 0; i < dim; ++i)
        {
            bounds.setLow(i, lower[i]);
            bounds.setHigh(i, upper[i]);
        }
        space->setBounds(bounds);
        std::shared_ptr<SeedStream> stream = seeds;
        space->setStateSamplerAllocator([stream](const ob::StateSpace *sp) -> ob::StateSamplerPtr {
            std::lock_guard<std::recursive_mutex> g(g_rng_mu);
            return std::make_shared<SeededSampler>(sp, stream->next());
        });

        si = std::make_shared<ob::SpaceInformation>(space);
        CallbackSlot *raw = slot.get();
        si->setStateValidityChecker(std::make_shared<CoreValidityChecker>(si.get(), raw));
        si->setMotionValidator(std::make_shared<CoreMotionValidator>(si.get(), raw));
        // Only consulted by planners that size steps by it (the validators
        // above use the core's resolution directly).
        double extent = space->getMaximumExtent();
        if (resolution > 0.0 && extent > 0.0)
            si->setStateValidityCheckingResolution(std::min(1.0, resolution / extent));
        si->setup();

        planner = variant->make(si, *seeds);
        for (const auto &kv : params)
            planner->params().setParam(kv.first, kv.second);
        dirty = false;
    }
};

extern "C" {

// Installs the log handler and seeds OMPL's process-wide seed generator.
// Only the first call has an effect (OMPL allows one global seed per process).
void mt_ompl_init(mt_log_fn log, int ompl_level, uint32_t global_seed)
{
    try
    {
        std::call_once(g_init_once, [&] {
            g_log = log;
            ompl::msg::useOutputHandler(&g_handler);
            g_level = static_cast<ompl::msg::LogLevel>(ompl_level);
            ompl::msg::setLogLevel(g_level);
            ompl::RNG::setSeed(global_seed == 0 ? 1u : global_seed);
        });
    }
    catch (...)
    {
    }
}

// Test hook: puts OMPL's own console handler back (it prints to stdout), so a
// test can show that its stdout check would catch OMPL output.
void mt_ompl_debug_use_console_handler()
{
    try
    {
        static ompl::msg::OutputHandlerSTD console;
        ompl::msg::useOutputHandler(&console);
    }
    catch (...)
    {
    }
}

uint32_t mt_ompl_version()
{
    return OMPL_VERSION_VALUE;
}

void mt_ompl_variant_names(mt_str_sink sink, void *ctx)
{
    try
    {
        for (const auto &v : variants())
            sink(ctx, v.name);
    }
    catch (...)
    {
    }
}

// Pushes "name\tdefault\trange suggestion" for each of the variant's OMPL
// parameters. Returns 0, or -1 with a message in `err`.
int mt_ompl_variant_params(const char *variant, mt_str_sink sink, void *ctx, char *err, size_t cap)
{
    try
    {
        const Variant *v = find_variant(variant);
        if (v == nullptr)
        {
            write_err(err, cap, std::string("unknown OMPL planner `") + variant + "`");
            return -1;
        }
        ob::PlannerPtr p = probe_planner(*v);
        std::vector<std::string> names;
        p->params().getParamNames(names);
        for (const auto &n : names)
        {
            const auto &param = p->params().getParam(n);
            std::string line = n + "\t" + param->getValue() + "\t" + param->getRangeSuggestion();
            sink(ctx, line.c_str());
        }
        return 0;
    }
    catch (const std::exception &e)
    {
        write_err(err, cap, std::string("OMPL failed while listing parameters: ") + e.what());
    }
    catch (...)
    {
        write_err(err, cap, "OMPL failed while listing parameters (unknown exception)");
    }
    return -1;
}

// Null with a message in `err` when the variant is unknown.
mt_planner *mt_planner_create(const char *variant, uint64_t seed, uint8_t optimize, char *err, size_t cap)
{
    try
    {
        const Variant *v = find_variant(variant);
        if (v == nullptr)
        {
            write_err(err, cap, std::string("unknown OMPL planner `") + variant + "`");
            return nullptr;
        }
        auto *p = new mt_planner();
        p->variant = v;
        p->seed = seed;
        p->optimize = optimize != 0;
        return p;
    }
    catch (const std::exception &e)
    {
        write_err(err, cap, std::string("OMPL failed while creating the planner: ") + e.what());
    }
    catch (...)
    {
        write_err(err, cap, "OMPL failed while creating the planner (unknown exception)");
    }
    return nullptr;
}

void mt_planner_destroy(mt_planner *p)
{
    try
    {
        delete p;
    }
    catch (...)
    {
    }
}

// 0 set; 1 unknown parameter; 2 the value was refused (message in `err`).
// Checked against a probe planner so that mistakes surface at creation, and
// remembered to be applied to every planner this handle builds.
int mt_planner_set_param(mt_planner *p, const char *name, const char *value, char *err, size_t cap)
{
    try
    {
        ob::PlannerPtr probe = probe_planner(*p->variant);
        if (!probe->params().hasParam(name))
            return 1;
        if (!probe->params().setParam(name, value))
        {
            write_err(err, cap, std::string("OMPL refused value `") + value + "` for parameter `" + name + "`");
            return 2;
        }
        p->params.emplace_back(name, value);
        p->dirty = true;
        return 0;
    }
    catch (const std::exception &e)
    {
        write_err(err, cap, std::string("OMPL refused value `") + value + "` for parameter `" + name + "`: " + e.what());
    }
    catch (...)
    {
        write_err(err, cap, std::string("OMPL refused value `") + value + "` for parameter `" + name + "`");
    }
    return 2;
}

void mt_planner_set_seed(mt_planner *p, uint64_t seed)
{
    p->seed = seed;
    p->dirty = true;
}

void mt_planner_clear(mt_planner *p)
{
    try
    {
        if (p->planner)
            p->planner->clear();
    }
    catch (...)
    {
        // A planner that cannot clear is rebuilt from scratch.
        p->dirty = true;
    }
}

// One solve attempt from a cleared planner. The path (exact solutions only)
// goes to `path_sink`. On MT_CRASH the reason is in `err`.
mt_attempt_result mt_planner_solve(mt_planner *p, const mt_space *space, const mt_callbacks *cb, const double *start,
                                   const double *goal, const mt_attempt *attempt, mt_path_sink path_sink,
                                   void *path_ctx, char *err, size_t cap)
{
    mt_attempt_result out{MT_CRASH, 0};
    std::atomic<uint64_t> polls{0};
    try
    {
        if (!p->matches(*space))
            p->build(*space);
        CallbackSlot *slot = p->slot.get();
        slot->cb = *cb;
        slot->failed.store(false);

        // Clearing and setting up may construct RNGs (nearest-neighbour
        // structures, STRIDE's GNAT): reseed first, under the lock.
        std::unique_lock<std::recursive_mutex> rng_lock(g_rng_mu);
        reseed_global(p->seeds->next());
        p->planner->clear();
        auto pdef = std::make_shared<ob::ProblemDefinition>(p->si);
        ob::ScopedState<> s(p->si->getStateSpace()), g(p->si->getStateSpace());
        for (unsigned i = 0; i < p->dim; ++i)
        {
            s[i] = start[i];
            g[i] = goal[i];
        }
        pdef->setStartAndGoalStates(s, g);
        if (p->variant->uses_objective)
        {
            auto obj = std::make_shared<ob::PathLengthOptimizationObjective>(p->si);
            // Feasibility planning: any path is good enough unless the caller
            // asked optimising planners to use their whole budget.
            if (!(p->optimize && p->variant->optimizing))
                obj->setCostThreshold(obj->infiniteCost());
            pdef->setOptimizationObjective(obj);
        }
        p->planner->setProblemDefinition(pdef);
        if (!p->planner->isSetup())
            p->planner->setup();
        rng_lock.unlock();

        const uint64_t max_iters = attempt->max_iterations;
        ob::PlannerTerminationCondition stop_ptc([slot, &polls, max_iters] {
            uint64_t n = polls.fetch_add(1, std::memory_order_relaxed) + 1;
            return slot->stop_requested() || slot->failed.load(std::memory_order_relaxed) ||
                   (max_iters != 0 && n > max_iters);
        });
        ob::PlannerTerminationCondition ptc =
            attempt->time_s > 0.0 ?
                ob::plannerOrTerminationCondition(ob::timedPlannerTerminationCondition(attempt->time_s), stop_ptc) :
                stop_ptc;

        ob::PlannerStatus st = p->planner->solve(ptc);
        out.iterations = polls.load();

        if (slot->failed.load())
        {
            out.status = MT_CALLBACK_FAILED;
        }
        else if (st == ob::PlannerStatus::EXACT_SOLUTION && pdef->hasExactSolution())
        {
            auto path = pdef->getSolutionPath()->as<og::PathGeometric>();
            og::PathGeometric copy(*path);
            if (attempt->simplify != 0)
            {
                SeededSimplifier simplifier(p->si, p->seeds->next());
                ob::PlannerTerminationCondition simplify_ptc =
                    attempt->simplify_time_s > 0.0 ?
                        ob::plannerOrTerminationCondition(
                            ob::timedPlannerTerminationCondition(attempt->simplify_time_s),
                            ob::PlannerTerminationCondition(
                                [slot] { return slot->stop_requested() || slot->failed.load(); })) :
                        ob::PlannerTerminationCondition([slot] { return slot->stop_requested() || slot->failed.load(); });
                simplifier.simplify(copy, simplify_ptc);
            }
            if (slot->failed.load())
            {
                out.status = MT_CALLBACK_FAILED;
            }
            else
            {
                for (std::size_t i = 0; i < copy.getStateCount(); ++i)
                    path_sink(path_ctx, values(copy.getState(i)));
                out.status = MT_EXACT;
            }
        }
        else if (slot->stop_requested())
            out.status = MT_STOPPED;
        else if (st == ob::PlannerStatus::INVALID_START)
            out.status = MT_INVALID_START;
        else if (st == ob::PlannerStatus::INVALID_GOAL)
            out.status = MT_INVALID_GOAL;
        else if (st == ob::PlannerStatus::APPROXIMATE_SOLUTION)
            out.status = MT_APPROXIMATE;
        else if (st == ob::PlannerStatus::TIMEOUT || st == ob::PlannerStatus::ABORT ||
                 st == ob::PlannerStatus::EXACT_SOLUTION)
            out.status = MT_NO_SOLUTION;
        else
        {
            out.status = MT_CRASH;
            write_err(err, cap, std::string("OMPL ") + p->variant->name + " returned status `" + st.asString() + "`");
        }
        // Drop the core's callbacks: they die with this call.
        slot->cb = mt_callbacks{};
    }
    catch (const std::exception &e)
    {
        out.status = MT_CRASH;
        write_err(err, cap, std::string("OMPL threw an exception: ") + e.what());
        p->dirty = true;
        if (p->slot)
            p->slot->cb = mt_callbacks{};
    }
    catch (...)
    {
        out.status = MT_CRASH;
        write_err(err, cap, "OMPL threw an unknown exception");
        p->dirty = true;
        if (p->slot)
            p->slot->cb = mt_callbacks{};
    }
    out.iterations = polls.load();
    return out;
}

}  // extern "C"
