// Differential (event) coding of camera frames (docs/design.md §4, ball
// avoidance): a pixel whose brightness changed by more than a threshold since
// the previous frame emits an event with the sign of the change. A static
// scene gives no events.
#ifndef SPIKEFLY_PHYSICS_EVENTS_H_
#define SPIKEFLY_PHYSICS_EVENTS_H_

#include <cstdint>
#include <span>
#include <type_traits>
#include <vector>

#include <opencv2/core.hpp>

namespace spikefly::physics {

// Sensitivity of the differential coder.
struct EventParams {
  int threshold_gray = 10;  // a pixel emits an event when |change| > this (gray levels, 0-255)
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, EventParams>
void VisitFields(Params& p, Visitor&& v) {
  v("threshold_gray", p.threshold_gray, "a pixel emits an event when |change| > this (0-255)");
}

// Throws std::invalid_argument "<field>: ..." for an unusable configuration.
void Validate(const EventParams& p);

// One event: pixel index row * width + col, polarity +1 (brighter) or -1.
struct PixelEvent {
  std::int32_t pixel = 0;
  std::int8_t polarity = 0;
};

// Appends to `events` (cleared first) the events between two frames of the
// same size (CV_8UC1), in pixel order. Allocates nothing when events has the
// capacity of one event per pixel (reserve it once).
void EncodeEvents(const cv::Mat& previous, const cv::Mat& current, const EventParams& p,
                  std::vector<PixelEvent>& events);

// An image of the events for people: gray 128, white for +1, black for -1.
void DrawEvents(std::span<const PixelEvent> events, int width, int height, cv::Mat& image);

}  // namespace spikefly::physics

#endif  // SPIKEFLY_PHYSICS_EVENTS_H_
