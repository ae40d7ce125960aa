#include "server/engine/safetensors.h"

#include <cstring>

#include <gtest/gtest.h>

namespace spikefly::engine {
namespace {

WeightsExport Sample() {
  WeightsExport w;
  w.metadata = {{"scenario", "gridworld"}, {"tau0_ms", 150.0}, {"shapes", {{10, 25}, {4, 25}}}};
  w.tensors.push_back({"critic.layer0.weight", {2, 3}, {0.5f, -1.f, 2.f, 3.25f, 4.f, 5.f}});
  w.tensors.push_back({"actor.layer0.weight", {1, 1}, {7.f}});
  return w;
}

TEST(Safetensors, LayoutFollowsTheFormat) {
  const std::string bytes = WriteSafetensors(Sample());
  std::uint64_t n = 0;
  for (int i = 0; i < 8; ++i) n |= std::uint64_t{static_cast<unsigned char>(bytes[i])} << (8 * i);
  EXPECT_EQ(n % 8, 0u) << "data must start 8-byte aligned";
  ASSERT_EQ(bytes.size(), 8 + n + 7 * sizeof(float));
  const auto header = nlohmann::json::parse(bytes.substr(8, n));
  EXPECT_EQ(header["critic.layer0.weight"]["dtype"], "F32");
  EXPECT_EQ(header["critic.layer0.weight"]["shape"], nlohmann::json({2, 3}));
  EXPECT_EQ(header["critic.layer0.weight"]["data_offsets"], nlohmann::json({0, 24}));
  EXPECT_EQ(header["actor.layer0.weight"]["data_offsets"], nlohmann::json({24, 28}));
  EXPECT_EQ(header["__metadata__"]["scenario"], "gridworld");
  EXPECT_EQ(header["__metadata__"]["tau0_ms"], "150.0");  // every metadata value is a string
  float v = 0;
  std::memcpy(&v, bytes.data() + 8 + n + 3 * sizeof(float), sizeof v);
  EXPECT_EQ(v, 3.25f);
}

TEST(Safetensors, RoundTrips) {
  const WeightsExport back = ReadSafetensors(WriteSafetensors(Sample()));
  ASSERT_EQ(back.tensors.size(), 2u);
  EXPECT_EQ(back.tensors[0].data, Sample().tensors[0].data);
  EXPECT_EQ(back.metadata["tau0_ms"], 150.0);
  EXPECT_EQ(back.metadata["shapes"], Sample().metadata["shapes"]);
  EXPECT_EQ(back.tensors[1].name, "actor.layer0.weight") << "tensors come back in file order";
}

// The format allows a tensor with a zero in its shape (no bytes); CI's
// fuzzer found the reader passing a null pointer to memcpy for one.
TEST(Safetensors, RoundTripsAnEmptyTensor) {
  WeightsExport w;
  w.tensors.push_back({"empty", {0, 3}, {}});
  const WeightsExport back = ReadSafetensors(WriteSafetensors(w));
  ASSERT_EQ(back.tensors.size(), 1u);
  EXPECT_EQ(back.tensors[0].shape, (std::vector<std::int64_t>{0, 3}));
  EXPECT_TRUE(back.tensors[0].data.empty());
}

TEST(Safetensors, RejectsTruncatedAndInconsistentFiles) {
  const std::string bytes = WriteSafetensors(Sample());
  EXPECT_THROW(ReadSafetensors(bytes.substr(0, 5)), std::invalid_argument);
  EXPECT_THROW(ReadSafetensors(bytes.substr(0, bytes.size() - 4)), std::invalid_argument);
  std::string huge = bytes;
  huge[7] = '\x7f';
  EXPECT_THROW(ReadSafetensors(huge), std::invalid_argument);
  WeightsExport bad = Sample();
  bad.tensors[0].shape = {5, 5};
  EXPECT_THROW(WriteSafetensors(bad), std::invalid_argument);
}

}  // namespace
}  // namespace spikefly::engine
