// The two agents trained on ball avoidance by the same engine, behind one
// interface: the spiking hidden-layer actor-critic (snn/hidden_actor_critic.h)
// and a conventional (non-spiking) Eigen MLP actor-critic with the same input
// and hidden sizes. A BallAgent is the model, shared read-only by every worker
// while a batch runs; a BallAgentWorker is one episode's scratch.
//
// The decision clock (1 ms, shared with the physics):
//  * spiking: a window opens on the newest frame's events right after the
//    previous decision; the network is stepped with the physics; the first
//    actor spike decides, its step count is the decision time. For learning
//    the window is simulated on with its inputs frozen (critic value, every
//    actor's time); that costs wall time, not simulated time.
//  * conventional: it needs a fresh frame: a window opens after its previous
//    decision and closes at the next frame, where one forward pass decides.
//    Its decision time is therefore the time to the next frame (one frame
//    period, 32.3 ms at 31 fps); its frame-to-action time is the measured
//    compute of that forward pass on this CPU.
#ifndef SPIKEFLY_SERVER_ENGINE_BALL_AGENTS_H_
#define SPIKEFLY_SERVER_ENGINE_BALL_AGENTS_H_

#include <cstdint>
#include <memory>
#include <random>
#include <span>
#include <string>
#include <type_traits>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "physics/events.h"
#include "scenarios/ball_policies.h"
#include "server/engine/trainer.h"
#include "snn/hidden_actor_critic.h"

namespace spikefly::engine {

// What both agents perceive, as indices of active input neurons (each
// DC-driven for the spiking agent, 1 for the conventional one):
//  * the camera's events of the newest `frames` frames, each frame age on its
//    own copy of the pixel grid (age 0 = the newest; with pool_px > 1 the
//    grid of pool_px x pool_px cells: a cell's neuron is driven when any of
//    its pixels has an event, a coarser event camera), and, with `polarity`,
//    brightening and darkening events on separate copies: motion and its
//    direction are then visible within one window;
//  * with odometry_bins > 0, the UAV's own lateral offset from its start
//    (one-hot over odometry_bins bins spanning +-odometry_range_m) and the
//    sign of its lateral velocity (2 neurons, |v| > odometry_speed_mps):
//    what a flight controller knows, so that it can fly back once the ball
//    has gone (the blind policies use it too);
//  * with clock_bins > 0, the time since the episode started, counted in
//    camera frames (one-hot, clock_bin_frames frames per bin, the last bin
//    open): the flight's own clock, which the blind policies time their
//    dodge with (it tells nothing of the release, which the camera shows);
//  * with any stats_*_bins > 0, an event-statistics code (a fixed, non-learned
//    "retina" stage computed from the same events, docs/results.md "Sixth
//    pass (ball7)"): of the newest frame's events, population-coded, each
//    quantity on its own bins: the blob's horizontal and vertical centroid
//    (over the image), its extent (the larger side of the events' bounding
//    box, log-spaced bins from 1 px to stats_extent_max_px: looming), the
//    event count (log-spaced from 1 to stats_count_max), and, against the
//    frame stats_lag_frames before it (when both have events), the
//    centroid's shift (bearing drift, horizontal and vertical, over
//    +-stats_shift_range_px and +-stats_shift_y_range_px) and the extent's change (over
//    +-stats_growth_range_px). Each value drives its bin and stats_spread
//    bins on each side (0: one-hot; k: overlapping receptive fields, a
//    coarse population code); each such neuron is repeated stats_copies
//    times (its weight in the sum grows with the copies). A frame without
//    events drives none of them. With pixels 0 the event grid is left out
//    and the agent sees the statistics (with odometry and clock) alone.
//  * with track_state 1 or any track_*_bins > 0, a tracker code (a fixed,
//    non-learned stage, docs/results.md "Seventh pass (ball8)"): at every
//    frame the camera heuristic's perception (scenarios::BallTracker: blob,
//    release, ballistic fit over the last camera_policy.max_frames blobs;
//    not its planner, not the true state) runs on the same events and
//    odometry, and what a dodge decision needs is population-coded:
//    track_state: 4 neurons, one driven: the ball seen still in the hand /
//    released but not yet fitted / tracked and approaching / tracked and
//    past the UAV's plane (x = 0); while approaching, the predicted lateral
//    miss at that plane relative to the UAV's current offset (signed, over
//    +-track_miss_range_m), the vertical miss (over +-track_miss_z_range_m),
//    the time from the newest frame to the crossing (over [0,
//    track_tta_max_ms], last bin open) and the number of blobs in the fit
//    (over [0, track_frames_max], the estimate's confidence), and the ball's
//    lateral velocity (over +-track_vy_range_mps: the slope of its path
//    across the UAV's, which decides the side to dodge to); each with
//    track_spread neighbours on each side, each neuron track_copies times.
//    Before the ball is seen nothing of it is driven.
// The input layout: [event grid (pixels 1)] [odometry] [clock] [statistics]
// [tracker]; with every stats_*_bins and track_* 0 and pixels 1 (the
// defaults) it is the layout of the configurations before the statistics
// existed, index for index.
struct BallInputParams {
  int frames = 1;                  // camera frames on the input, newest first
  int polarity = 0;                // 1: on and off events on separate neurons
  int pool_px = 1;                 // events pooled into pool_px x pool_px cells, one input neuron per cell
  int odometry_bins = 0;           // bins of the lateral offset (0 = no odometry input)
  double odometry_range_m = 1.0;   // the bins span +-this (outer bins open)
  double odometry_speed_mps = 0.3;  // lateral speed above this drives a direction neuron
  int clock_bins = 0;              // one-hot bins of the time since the start (0 = no clock input)
  int clock_bin_frames = 3;        // camera frames per clock bin (3 frames = 97 ms at 31 fps)
  int pixels = 1;                  // 1: the event grid on the input; 0: left out (statistics alone)
  int stats_x_bins = 0;            // bins of the events' horizontal centroid (0 = none)
  int stats_y_bins = 0;            // bins of the vertical centroid (0 = none)
  int stats_extent_bins = 0;       // log-spaced bins of the blob's extent (0 = none)
  double stats_extent_max_px = 24.0;  // the extent bins span [1, this] px (outer bins open)
  int stats_count_bins = 0;        // log-spaced bins of the event count (0 = none)
  double stats_count_max = 300.0;  // the count bins span [1, this] events (last bin open)
  int stats_shift_x_bins = 0;      // bins of the horizontal centroid shift over the lag (0 = none)
  int stats_shift_y_bins = 0;      // bins of the vertical centroid shift (0 = none)
  double stats_shift_range_px = 3.0;  // the horizontal shift bins span +-this (outer bins open)
  double stats_shift_y_range_px = 3.0;  // the vertical shift bins span +-this (outer bins open)
  int stats_growth_bins = 0;       // bins of the extent's change over the lag (0 = none)
  double stats_growth_range_px = 3.0;  // the growth bins span +-this (outer bins open)
  int stats_lag_frames = 1;        // shift and growth: newest frame against the one this many frames before
  int stats_spread = 0;            // bins driven on each side of the value's (0 = one-hot)
  int stats_copies = 1;            // input neurons per statistics bin
  int track_state = 0;             // 1: the tracker's state on 4 neurons (in hand, released, approaching, past)
  int track_miss_bins = 0;         // bins of the predicted lateral miss (0 = none)
  double track_miss_range_m = 2.0;  // the lateral miss bins span +-this (outer bins open)
  int track_miss_z_bins = 0;       // bins of the predicted vertical miss (0 = none)
  double track_miss_z_range_m = 1.0;  // the vertical miss bins span +-this (outer bins open)
  int track_tta_bins = 0;          // bins of the predicted time to the crossing (0 = none)
  double track_tta_max_ms = 1000.0;  // the time bins span [0, this] ms (last bin open)
  int track_frames_bins = 0;       // bins of the number of blobs in the fit (0 = none)
  int track_frames_max = 40;       // the fit-size bins span [0, this] blobs (last bin open)
  int track_vy_bins = 0;           // bins of the ball's estimated lateral velocity (0 = none)
  double track_vy_range_mps = 3.0;  // the lateral velocity bins span +-this (outer bins open)
  int track_spread = 0;            // tracker bins driven on each side of the value's (0 = one-hot)
  int track_copies = 1;            // input neurons per tracker bin (and state neuron)
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, BallInputParams>
void VisitFields(Params& p, Visitor&& v) {
  v("frames", p.frames, "camera frames on the input (newest first), each age on its own neurons");
  v("polarity", p.polarity, "1: brightening and darkening events on separate neurons");
  v("pool_px", p.pool_px,
    "events pooled into pool_px x pool_px pixel cells, one input neuron per cell (1 = one per pixel)");
  v("odometry_bins", p.odometry_bins, "one-hot bins of the UAV's lateral offset from its start (0 = none)");
  v("odometry_range_m", p.odometry_range_m, "the odometry bins span +-this (outer bins open)");
  v("odometry_speed_mps", p.odometry_speed_mps, "lateral speed above this drives a direction neuron");
  v("clock_bins", p.clock_bins, "one-hot bins of the time since the episode started (0 = no clock input)");
  v("clock_bin_frames", p.clock_bin_frames, "camera frames per clock bin (the last bin is open)");
  v("pixels", p.pixels, "1: the event grid on the input; 0: left out (the statistics, odometry, clock alone)");
  v("stats_x_bins", p.stats_x_bins, "bins of the newest frame's event centroid, horizontal (0 = none)");
  v("stats_y_bins", p.stats_y_bins, "bins of the event centroid, vertical (0 = none)");
  v("stats_extent_bins", p.stats_extent_bins,
    "log-spaced bins of the events' extent (bounding box's larger side; 0 = none)");
  v("stats_extent_max_px", p.stats_extent_max_px, "the extent bins span [1, this] px (outer bins open)");
  v("stats_count_bins", p.stats_count_bins, "log-spaced bins of the frame's event count (0 = none)");
  v("stats_count_max", p.stats_count_max, "the count bins span [1, this] events (last bin open)");
  v("stats_shift_x_bins", p.stats_shift_x_bins,
    "bins of the horizontal centroid shift since stats_lag_frames before (bearing drift; 0 = none)");
  v("stats_shift_y_bins", p.stats_shift_y_bins, "bins of the vertical centroid shift (0 = none)");
  v("stats_shift_range_px", p.stats_shift_range_px, "the horizontal shift bins span +-this px (outer bins open)");
  v("stats_shift_y_range_px", p.stats_shift_y_range_px, "the vertical shift bins span +-this px (outer bins open)");
  v("stats_growth_bins", p.stats_growth_bins, "bins of the extent's change since stats_lag_frames before (0 = none)");
  v("stats_growth_range_px", p.stats_growth_range_px, "the growth bins span +-this px (outer bins open)");
  v("stats_lag_frames", p.stats_lag_frames, "shift and growth compare the newest frame with the one this many before");
  v("stats_spread", p.stats_spread, "statistics: bins driven on each side of the value's (0 = one-hot)");
  v("stats_copies", p.stats_copies, "input neurons per statistics bin");
  v("track_state", p.track_state,
    "1: the tracker's state on 4 neurons (ball in hand, released, tracked approaching, past the UAV)");
  v("track_miss_bins", p.track_miss_bins,
    "bins of the tracker's predicted lateral miss at the UAV's plane, relative to the UAV (0 = none)");
  v("track_miss_range_m", p.track_miss_range_m, "the lateral miss bins span +-this (outer bins open)");
  v("track_miss_z_bins", p.track_miss_z_bins, "bins of the tracker's predicted vertical miss (0 = none)");
  v("track_miss_z_range_m", p.track_miss_z_range_m, "the vertical miss bins span +-this (outer bins open)");
  v("track_tta_bins", p.track_tta_bins, "bins of the tracker's predicted time from the newest frame to the crossing (0 = none)");
  v("track_tta_max_ms", p.track_tta_max_ms, "the time bins span [0, this] ms (last bin open)");
  v("track_frames_bins", p.track_frames_bins, "bins of the number of blobs in the tracker's fit (0 = none)");
  v("track_frames_max", p.track_frames_max, "the fit-size bins span [0, this] blobs (last bin open)");
  v("track_vy_bins", p.track_vy_bins,
    "bins of the tracker's estimated lateral ball velocity (the slope of its path across the UAV's; 0 = none)");
  v("track_vy_range_mps", p.track_vy_range_mps, "the lateral velocity bins span +-this m/s (outer bins open)");
  v("track_spread", p.track_spread, "tracker: bins driven on each side of the value's (0 = one-hot)");
  v("track_copies", p.track_copies, "input neurons per tracker bin and state neuron");
}
void Validate(const BallInputParams& p);

// Turns frames and the UAV's state into active input indices. Sized once;
// allocates nothing after construction.
class BallInputEncoder {
 public:
  // A camera of width_px x height_px (pixel index row * width_px + col).
  // Without the scenario there is no tracker: the layout (n_inputs) is
  // right, but with a tracker code on, PushFrame throws std::logic_error.
  BallInputEncoder(const BallInputParams& p, int width_px, int height_px);
  // The scenario's camera, and, with a tracker code on, its tracker (the
  // camera heuristic's perception with `camera`'s settings).
  BallInputEncoder(const BallInputParams& p, const scenarios::BallAvoidanceParams& scenario,
                   const scenarios::BallCameraParams& camera = {});
  // A camera of one row of n_pixels.
  BallInputEncoder(const BallInputParams& p, int n_pixels) : BallInputEncoder(p, n_pixels, 1) {}
  int n_inputs() const { return n_inputs_; }
  int n_pixels() const { return n_pixels_; }
  int n_cells() const { return n_cells_; }  // input neurons per frame age and polarity
  // Forgets the frames (a new episode).
  void Reset();
  // A new frame's events (no tracker code).
  void PushFrame(std::span<const physics::PixelEvent> events);
  // A new frame's events, its capture time and the UAV's lateral offset and
  // rate when it arrived (what the tracker reads with the events).
  void PushFrame(std::span<const physics::PixelEvent> events, double frame_time_ms, double y_m, double v_mps);
  // The active inputs now, for a UAV at lateral offset y_m moving at v_mps.
  std::span<const std::int32_t> Encode(double y_m, double v_mps);
  // First input index of the statistics code (n_inputs() when it is off).
  int stats_first() const { return stats_first_; }
  // First input index of the tracker code (n_inputs() when it is off).
  int track_first() const { return track_first_; }

  // What the tracker stage reads off the estimate at the newest frame.
  enum class TrackPhase { kNone = -1, kInHand = 0, kReleased = 1, kApproaching = 2, kPast = 3 };
  struct TrackFeatures {
    TrackPhase phase = TrackPhase::kNone;
    double cross_y_m = 0.0;   // predicted lateral offset at the UAV's plane (approaching)
    double miss_z_m = 0.0;    // predicted height there above the start's altitude
    double tta_ms = 0.0;      // from the newest frame's capture to the crossing
    double vy_mps = 0.0;      // the ball's lateral velocity
    int frames = 0;           // blobs in the fit
  };
  const TrackFeatures& track() const { return track_; }
  // The tracker (nullptr without a tracker code).
  const scenarios::BallTracker* tracker() const { return tracker_.get(); }

  // One frame's event statistics (the retina stage).
  struct FrameStats {
    int count = 0;             // events
    double x_px = 0, y_px = 0;  // centroid (pixel centres at col + 0.5, row + 0.5)
    double extent_px = 0;      // larger side of the bounding box, in pixels (>= 1 with events)
  };
  // The newest frame's (all zero before the first frame).
  const FrameStats& newest_stats() const { return stats_[static_cast<std::size_t>(stats_newest_)]; }

 private:
  // Drives bins [bin - spread, bin + spread] of a quantity with `bins` bins
  // whose first input is `first` (each bin stats_copies neurons).
  // The events' part of PushFrame (history and statistics).
  void PushEvents(std::span<const physics::PixelEvent> events);
  void DriveBins(int first, int bins, int bin) { DriveBins(first, bins, bin, p_.stats_spread, p_.stats_copies); }
  void DriveBins(int first, int bins, int bin, int spread, int copies);

  BallInputParams p_;
  int width_, height_, n_pixels_, cells_x_, n_cells_, n_inputs_, odometry_first_, clock_first_;
  int stats_first_ = 0;
  // First input of each statistics quantity (x, y, extent, count, shift x, shift y, growth).
  int stats_x_first_ = 0, stats_y_first_ = 0, stats_extent_first_ = 0, stats_count_first_ = 0;
  int stats_shift_x_first_ = 0, stats_shift_y_first_ = 0, stats_growth_first_ = 0;
  bool stats_on_ = false;
  // First input of the tracker's state, lateral miss, vertical miss, time to arrival, fit size.
  int track_first_ = 0, track_state_first_ = 0, track_miss_first_ = 0, track_miss_z_first_ = 0;
  int track_tta_first_ = 0, track_frames_first_ = 0, track_vy_first_ = 0;
  bool track_on_ = false;
  std::unique_ptr<scenarios::BallTracker> tracker_;
  double track_altitude_m_ = 0.0;
  TrackFeatures track_;
  std::vector<FrameStats> stats_;  // ring of stats_lag_frames + 1 frames' statistics
  int stats_newest_ = 0, stats_stored_ = 0;
  int frames_seen_ = 0;  // frames pushed since Reset
  std::vector<std::uint8_t> seen_;  // (n_inputs) marks while encoding: each input once
  std::vector<std::vector<physics::PixelEvent>> history_;  // ring of `frames` frames
  int newest_ = 0, stored_ = 0;
  std::vector<std::int32_t> active_;
};

// The conventional actor-critic: x (input active: 1, else 0) ->
// tanh hidden (n_hidden per head) -> 3 logits (softmax policy) / 1 value.
struct MlpParams {
  int n_hidden = 256;          // hidden units per head, as the spiking agent
  double alpha = 0.004;        // critic learning rate (the linear value sums 256 units: keep alpha * 256 < 2)
  double beta = 0.03;          // actor learning rate
  double init_in_std = 0.1;    // input -> hidden weights ~ N(0, std)
  double init_out_std = 0.05;  // hidden -> output weights ~ N(0, std)
  double entropy_bonus = 0.0;  // weight of the policy-entropy gradient
  int sparse_input = 0;        // 1: the forward pass sums only the columns of event pixels
                               // (exact; 0 = the conventional dense matrix-vector product)
  double max_grad_norm = 1.0;  // > 0: a batch's update is scaled down to at most this L2 norm
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, MlpParams>
void VisitFields(Params& p, Visitor&& v) {
  v("n_hidden", p.n_hidden, "hidden units per head");
  v("alpha", p.alpha, "critic learning rate");
  v("beta", p.beta, "actor learning rate");
  v("init_in_std", p.init_in_std, "initial input->hidden weights ~ N(0, std)");
  v("init_out_std", p.init_out_std, "initial hidden->output weights ~ N(0, std)");
  v("entropy_bonus", p.entropy_bonus, "weight of the policy-entropy gradient");
  v("sparse_input", p.sparse_input,
    "1: forward pass over the event pixels' columns only (exact); 0: the conventional dense product");
  v("max_grad_norm", p.max_grad_norm, "> 0: a batch's update is scaled down to at most this L2 norm");
}
void Validate(const MlpParams& p);

// A gradient (or update) shaped like an agent's parameter blocks, in one of
// two forms:
//  * sparse (the ball agents' MakeGradient): block 0, one column per input
//    neuron, is `input`, which stores only the columns written (a ball
//    episode drives a few hundred of its 12 299 inputs); blocks[0] is empty
//    (0 x 0) and blocks[1], ... are dense;
//  * dense (input.rows() == 0): every block in `blocks`, `touched` marking
//    the columns of block 0 written.
// Clear, Add, the squared norm, the reduce's records and the update cost the
// touched columns of block 0 (plus the small dense blocks), in both forms.
struct AgentGradient {
  snn::SparseColumns input;           // sparse form: block 0
  std::vector<snn::Weights> blocks;   // sparse form: blocks[0] empty
  std::vector<std::uint8_t> touched;  // dense form: (block 0 columns)

  bool sparse() const { return input.rows() > 0; }
  // Block 0's shape (either form).
  Eigen::Index input_rows() const { return sparse() ? input.rows() : blocks[0].rows(); }
  Eigen::Index input_cols() const { return sparse() ? input.cols() : blocks[0].cols(); }
  void Clear();
  // this += other (the same form): the columns of block 0 other touched,
  // the other blocks whole.
  void Add(const AgentGradient& other);
  // Block 0's columns in ascending order (each column's sum of squares in
  // Scalar, added in double), then the other blocks.
  double SquaredNorm() const;
};

// A zero gradient in the sparse form, shaped like `blocks` (block 0 sparse,
// with room for `reserve` columns before its storage grows).
AgentGradient MakeSparseGradient(const std::vector<snn::Weights>& blocks, int reserve = 256);

// What one decision gives.
struct BallDecision {
  int greedy = -1;               // the action the agent takes when not exploring (-1: none)
  double value = 0.0;            // critic V(s)
  std::vector<double> policy;    // (3) pi(a|s)
  int hidden_active = 0;         // hidden neurons that fired / tanh units with |h| > 0.5
};

class BallAgentWorker;

// The model shared by the workers of a batch.
class BallAgent {
 public:
  virtual ~BallAgent() = default;
  virtual std::string kind() const = 0;  // "snn" or "ann"
  virtual void InitWeights(std::mt19937_64& rng) = 0;
  // A worker with `slots` decision slots (windows kept for the TD(lambda) update).
  virtual std::unique_ptr<BallAgentWorker> MakeWorker(int slots) const = 0;
  virtual AgentGradient MakeGradient() const = 0;
  // weights += scale * g, then the agent's constraints (clips, blocks).
  virtual void Apply(const AgentGradient& g, double scale) = 0;
  // A training schedule's policy temperature (spiking agent; 0 = the parameters').
  virtual void SetTemperature(double) {}
  // Largest L2 norm of a batch update (0 = none).
  virtual double max_grad_norm() const = 0;
  virtual std::vector<Tensor> Tensors() const = 0;
  // Loads tensors made by Tensors() (names and shapes checked).
  virtual void LoadTensors(const WeightsExport& w) = 0;
  // Layer shapes and decoding, for the export's metadata.
  virtual nlohmann::json Describe() const = 0;
};

// One episode's scratch: a fixed number of decision slots, each keeping one
// decision's window (spikes or activations) until its TD(lambda) update,
// which needs the values of the decisions after it.
class BallAgentWorker {
 public:
  virtual ~BallAgentWorker() = default;
  virtual int slots() const = 0;
  // Makes `slot` the current one (Open, Tick, Finish, window_ms, Raster act on it).
  virtual void Select(int slot) = 0;
  // Whether the windows opened from now on will be learned from
  // (Finish(true), Learn); true after construction. With false the worker
  // may compute only what the greedy action needs (the actor head: the
  // decision's value then reads 0 and hidden_active counts the actor's
  // units), with the same action and decision time.
  virtual void SetLearning(bool learning) = 0;
  // Opens a decision window in the current slot on the active inputs (a
  // BallInputEncoder's: event pixels of the newest frames, odometry).
  virtual void Open(std::span<const std::int32_t> inputs) = 0;
  // One millisecond of the open window; `frame_ready` with `inputs`: a new
  // frame arrived at this millisecond. Returns true when the decision is made.
  virtual bool Tick(bool frame_ready, std::span<const std::int32_t> inputs) = 0;
  // Reads the decision of the current slot; with `learning`, completes what
  // the TD update needs first (the spiking window runs on, inputs frozen).
  virtual const BallDecision& Finish(bool learning) = 0;
  // Adds the actor-critic update of the decision in `slot` for `action`
  // with TD error (or lambda-advantage) `delta`.
  virtual void Learn(int slot, int action, double delta, AgentGradient& g) = 0;
  // Adds the imitation step of the decision in `slot` (a teacher's label,
  // docs/results.md "Fourth wave"): the actor's cross-entropy step towards
  // `label`, weight * dlog pi(label)/dW with pi = softmax(-t / temperature_ms)
  // over the actors that fired (the spiking agent: through the same
  // first-spike-time gradient as Learn; a silent label is pushed up from the
  // hidden neurons that fired; the conventional agent: its softmax logits,
  // temperature unused), plus the critic's TD step with `critic_delta`.
  virtual void Imitate(int slot, int label, double weight, double temperature_ms, double critic_delta,
                       AgentGradient& g) = 0;
  // Milliseconds since the current window opened.
  virtual int window_ms() const = 0;
  // True when a decision reads the frame that arrived at its own Tick (the
  // conventional agent's forward pass); false when it reads the events
  // given at Open (the spiking window, inputs fixed at its opening).
  virtual bool decides_on_newest_frame() const = 0;
  // Spike raster (or activations) of the current slot, for the live view.
  virtual nlohmann::json Raster() const = 0;
};

// The agents, for a camera of n_pixels.
std::unique_ptr<BallAgent> MakeSpikingBallAgent(const snn::LifParams& lif, const snn::HiddenActorCriticParams& p,
                                                int n_pixels);
std::unique_ptr<BallAgent> MakeMlpBallAgent(const MlpParams& p, int n_pixels);

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_BALL_AGENTS_H_
