// PNG encoding of a camera frame (8-bit gray) with libpng, for the live
// stream and the CLI's pictures; no OpenCV imgcodecs.
#ifndef SPIKEFLY_PHYSICS_PNG_H_
#define SPIKEFLY_PHYSICS_PNG_H_

#include <string>

#include <opencv2/core.hpp>

namespace spikefly::physics {

// The bytes of a PNG file holding gray (CV_8UC1, or CV_8UC3 as BGR).
// Throws std::invalid_argument naming "image" for another type or an empty image.
std::string EncodePng(const cv::Mat& gray);

// Standard base64 (RFC 4648, with padding) of bytes.
std::string Base64(const std::string& bytes);

}  // namespace spikefly::physics

#endif  // SPIKEFLY_PHYSICS_PNG_H_
