// The PNG encoder round-trips a camera frame through libpng's reader, and
// base64 matches RFC 4648's test vectors.
#include <string>

#include <gtest/gtest.h>
#include <png.h>

#include "physics/png.h"

namespace spikefly::physics {
namespace {

TEST(PngTest, GrayFrameRoundTripsThroughLibpng) {
  cv::Mat img(12, 17, CV_8UC1);
  for (int r = 0; r < img.rows; ++r)
    for (int c = 0; c < img.cols; ++c) img.at<std::uint8_t>(r, c) = static_cast<std::uint8_t>(r * 17 + c);
  const std::string bytes = EncodePng(img);
  ASSERT_GT(bytes.size(), 8u);
  EXPECT_EQ(bytes.substr(1, 3), "PNG");
  png_image image{};
  image.version = PNG_IMAGE_VERSION;
  ASSERT_NE(png_image_begin_read_from_memory(&image, bytes.data(), bytes.size()), 0);
  EXPECT_EQ(image.width, 17u);
  EXPECT_EQ(image.height, 12u);
  image.format = PNG_FORMAT_GRAY;
  cv::Mat back(12, 17, CV_8UC1);
  ASSERT_NE(png_image_finish_read(&image, nullptr, back.data, 17, nullptr), 0);
  EXPECT_EQ(cv::countNonZero(back != img), 0);
}

TEST(PngTest, RejectsAnEmptyImageNamingIt) {
  try {
    EncodePng(cv::Mat());
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind("image: ", 0), 0u);
  }
}

TEST(PngTest, Base64MatchesTheRfcVectors) {
  EXPECT_EQ(Base64(""), "");
  EXPECT_EQ(Base64("f"), "Zg==");
  EXPECT_EQ(Base64("fo"), "Zm8=");
  EXPECT_EQ(Base64("foo"), "Zm9v");
  EXPECT_EQ(Base64("foobar"), "Zm9vYmFy");
}

}  // namespace
}  // namespace spikefly::physics
