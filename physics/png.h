// PNG files of camera, event and edge images (and their base64 for JSON), written with libpng (not
// OpenCV's imgcodecs, whose Debian package pulls in GDAL, Mesa and more).
#ifndef SPIKEFLY_PHYSICS_PNG_H_
#define SPIKEFLY_PHYSICS_PNG_H_

#include <filesystem>
#include <string>

#include <opencv2/core.hpp>

namespace spikefly::physics {

// The PNG encoding of an 8-bit image: CV_8UC1 (grey), CV_8UC3 (BGR, as
// OpenCV stores colour) or CV_8UC4 (BGRA). Throws std::invalid_argument for
// any other type and std::runtime_error if libpng fails.
std::string EncodePng(const cv::Mat& image);

// Writes EncodePng(image) to `path`; throws std::runtime_error naming the
// path if it cannot be written.
void WritePng(const std::filesystem::path& path, const cv::Mat& image);

// Standard base64 (RFC 4648, with padding) of bytes (PNG frames in JSON).
std::string Base64(const std::string& bytes);

}  // namespace spikefly::physics

#endif  // SPIKEFLY_PHYSICS_PNG_H_
