#include "physics/png.h"

#include <png.h>

#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>

namespace spikefly::physics {
namespace {

// Decodes with libpng's reader into RGB(A) or grey bytes.
std::vector<unsigned char> Decode(const std::string& bytes, png_uint_32 format, png_uint_32& w, png_uint_32& h) {
  png_image image{};
  image.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_memory(&image, bytes.data(), bytes.size())) throw std::runtime_error(image.message);
  image.format = format;
  std::vector<unsigned char> out(PNG_IMAGE_SIZE(image));
  if (!png_image_finish_read(&image, nullptr, out.data(), 0, nullptr)) throw std::runtime_error(image.message);
  w = image.width;
  h = image.height;
  return out;
}

TEST(PngTest, ColourImagesRoundTripAsRgb) {
  cv::Mat bgr(2, 3, CV_8UC3);
  for (int r = 0; r < 2; ++r)
    for (int c = 0; c < 3; ++c) bgr.at<cv::Vec3b>(r, c) = cv::Vec3b(10 * c, 100 + r, 200 + c + r);  // B, G, R
  png_uint_32 w = 0, h = 0;
  const std::vector<unsigned char> rgb = Decode(EncodePng(bgr), PNG_FORMAT_RGB, w, h);
  ASSERT_EQ(w, 3u);
  ASSERT_EQ(h, 2u);
  for (int r = 0; r < 2; ++r)
    for (int c = 0; c < 3; ++c) {
      const unsigned char* px = &rgb[static_cast<std::size_t>(3 * (r * 3 + c))];
      EXPECT_EQ(px[0], 200 + c + r);  // R
      EXPECT_EQ(px[1], 100 + r);      // G
      EXPECT_EQ(px[2], 10 * c);       // B
    }
}

TEST(PngTest, GreyImagesRoundTrip) {
  cv::Mat grey(4, 5, CV_8UC1);
  for (int i = 0; i < 20; ++i) grey.data[i] = static_cast<unsigned char>(i * 12);
  png_uint_32 w = 0, h = 0;
  const std::vector<unsigned char> g = Decode(EncodePng(grey), PNG_FORMAT_GRAY, w, h);
  ASSERT_EQ(g.size(), 20u);
  for (int i = 0; i < 20; ++i) EXPECT_EQ(g[static_cast<std::size_t>(i)], i * 12);
}

TEST(PngTest, OtherTypesAreRejected) {
  EXPECT_THROW(EncodePng(cv::Mat(2, 2, CV_32FC1)), std::invalid_argument);
  EXPECT_THROW(EncodePng(cv::Mat()), std::invalid_argument);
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
