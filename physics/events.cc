#include "physics/events.h"

#include <cassert>

#include "physics/param_checks.h"

namespace spikefly::physics {

void Validate(const EventParams& p) {
  if (p.threshold_gray < 0 || p.threshold_gray > 254)
    check::Reject("threshold_gray", p.threshold_gray, "must be in [0, 254]");
}

void EncodeEvents(const cv::Mat& previous, const cv::Mat& current, const EventParams& p,
                  std::vector<PixelEvent>& events) {
  assert(previous.type() == CV_8UC1 && current.type() == CV_8UC1);
  assert(previous.size == current.size && previous.isContinuous() && current.isContinuous());
  events.clear();
  const std::uint8_t* a = previous.ptr<std::uint8_t>(0);
  const std::uint8_t* b = current.ptr<std::uint8_t>(0);
  const int n = static_cast<int>(current.total());
  for (int i = 0; i < n; ++i) {
    const int change = static_cast<int>(b[i]) - static_cast<int>(a[i]);
    if (change > p.threshold_gray) events.push_back({i, 1});
    else if (change < -p.threshold_gray) events.push_back({i, -1});
  }
}

void DrawEvents(std::span<const PixelEvent> events, int width, int height, cv::Mat& image) {
  image.create(height, width, CV_8UC1);
  image.setTo(128);
  std::uint8_t* px = image.ptr<std::uint8_t>(0);
  for (const PixelEvent& e : events) px[e.pixel] = e.polarity > 0 ? 255 : 0;
}

}  // namespace spikefly::physics
