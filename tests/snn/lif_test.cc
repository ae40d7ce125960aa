#include "snn/lif.h"

#include <cmath>
#include <stdexcept>
#include <string>

#include <gtest/gtest.h>

#include "snn/network.h"

namespace spikefly::snn {
namespace {

TEST(KernelTest, PeakIsOneAtTheRisingPeriod) {
  const LifModel model(LifParams{});
  EXPECT_NEAR(model.rise_ms(), 69.3147, 1e-4);
  EXPECT_NEAR(model.kappa(), 0.4725, 5e-5);
  EXPECT_NEAR(model.Kernel(model.rise_ms()), 1.0, 1e-12);
  EXPECT_NEAR(model.KernelSlope(model.rise_ms()), 0.0, 1e-12);
  // Nowhere higher than the peak; rising before it, decaying after it.
  for (double s = 0.05; s < 2000.0; s += 0.05) {
    EXPECT_LE(model.Kernel(s), 1.0 + 1e-12) << s;
    if (s < model.rise_ms() - 1e-6) {
      EXPECT_GT(model.KernelSlope(s), 0.0) << s;
    }
    if (s > model.rise_ms() + 1e-6) {
      EXPECT_LT(model.KernelSlope(s), 0.0) << s;
    }
  }
  EXPECT_EQ(model.Kernel(0.0), 0.0);
  EXPECT_EQ(model.Kernel(-3.0), 0.0);
}

TEST(KernelTest, RisingPeriodGrowsWithTau0AndPeakStaysOne) {
  double last_rise = 0.0;
  for (const double tau0 : {150.0, 250.0, 350.0}) {
    LifParams p;
    p.tau0_ms = tau0;
    const LifModel model(p);
    const double tau1 = tau0 / 4.0;
    EXPECT_NEAR(model.rise_ms(), tau0 * tau1 / (tau0 - tau1) * std::log(4.0), 1e-9);
    EXPECT_NEAR(model.Kernel(model.rise_ms()), 1.0, 1e-12);
    EXPECT_GT(model.rise_ms(), last_rise);
    last_rise = model.rise_ms();
  }
}

TEST(KernelTest, SlopeMatchesFiniteDifferences) {
  const LifModel model(LifParams{});
  for (double s = 1.0; s < 600.0; s += 7.3) {
    const double h = 1e-5;
    const double fd = (model.Kernel(s + h) - model.Kernel(s - h)) / (2 * h);
    EXPECT_NEAR(model.KernelSlope(s), fd, 1e-8) << s;
  }
}

TEST(KernelTest, TablesMatchTheFunction) {
  const LifModel model(LifParams{});
  for (int k = 0; k <= model.window_steps() + 1; ++k) {
    EXPECT_DOUBLE_EQ(model.KernelAtSteps(k), model.Kernel(k * 1.0));
    EXPECT_DOUBLE_EQ(model.KernelSlopeAtSteps(k), model.KernelSlope(k * 1.0));
  }
}

// After a spike the DC part relaxes exponentially from V_reset towards I.
TEST(InputNeuronTest, DcRelaxationIsTheClosedFormExponential) {
  const LifParams p;
  const LifModel model(p);
  InputState s = MakeInputState(model, 1);
  s.driven[0] = 1;
  ResetInputs(s);
  StepInputs(model, s, 0);
  ASSERT_EQ(s.spikes.size(), 1u);
  EXPECT_EQ(s.spikes[0].step, 0);
  for (int n = 1; n < model.isi_steps(); ++n) {
    StepInputs(model, s, n);
    const double closed = p.v_reset * std::exp(-n / p.tau_r_ms) + p.i_dc * (1 - std::exp(-n / p.tau_r_ms));
    EXPECT_NEAR(s.v[0], closed, 1e-12) << n;
  }
  EXPECT_EQ(s.spikes.size(), 1u);
}

TEST(InputNeuronTest, InterspikeIntervalIs22StepsWithDefaults) {
  const LifModel model(LifParams{});
  EXPECT_NEAR(model.isi_ms(), 50.0 * std::log(20.0 / 13.0), 1e-12);
  EXPECT_NEAR(model.isi_ms(), 21.54, 0.01);
  EXPECT_EQ(model.isi_steps(), 22);
  InputState s = MakeInputState(model, 1);
  s.driven[0] = 1;
  ResetInputs(s);
  for (int n = 0; n < 200; ++n) StepInputs(model, s, n);
  ASSERT_GE(s.spikes.size(), 9u);
  for (std::size_t k = 0; k < s.spikes.size(); ++k) EXPECT_EQ(s.spikes[k].step, 22 * static_cast<int>(k));
}

TEST(InputNeuronTest, InterspikeIntervalFollowsTheClosedForm) {
  for (const double i_dc : {8.0, 10.0, 12.5, 20.0, 30.0, 60.0}) {
    LifParams p;
    p.i_dc = i_dc;
    const LifModel model(p);
    const double closed = p.tau_r_ms * std::log((i_dc - p.v_reset) / (i_dc - p.theta));
    EXPECT_NEAR(model.isi_ms(), closed, 1e-12);
    // On the grid the neuron fires at the first step after the crossing.
    EXPECT_EQ(model.isi_steps(), static_cast<int>(std::floor(closed)) + 1) << i_dc;
    InputState s = MakeInputState(model, 1);
    s.driven[0] = 1;
    ResetInputs(s);
    for (int n = 0; n <= 3 * model.isi_steps(); ++n) StepInputs(model, s, n);
    ASSERT_EQ(s.spikes.size(), 4u) << i_dc;
    EXPECT_EQ(s.spikes[3].step, 3 * model.isi_steps());
  }
}

void ExpectRejected(LifParams p, const std::string& field) {
  try {
    Validate(p);
    ADD_FAILURE() << "accepted a bad " << field;
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind(field + ": ", 0), 0u) << e.what();
  }
  EXPECT_THROW(LifModel{p}, std::invalid_argument);
}

TEST(LifParamsTest, InvalidParametersAreRejectedNamingTheField) {
  EXPECT_NO_THROW(Validate(LifParams{}));
  LifParams p;
  p.dt_ms = 0;
  ExpectRejected(p, "dt_ms");
  p = {};
  p.tau0_ms = -150;
  ExpectRejected(p, "tau0_ms");
  p = {};
  p.theta = std::nan("");
  ExpectRejected(p, "theta");
  p = {};
  p.v_reset = 1;
  ExpectRejected(p, "v_reset");
  p = {};
  p.tau_r_ms = 0;
  ExpectRejected(p, "tau_r_ms");
  p = {};
  p.i_dc = 1.5;  // below theta: a driven input would never fire
  ExpectRejected(p, "i_dc");
  p = {};
  p.window_ms = 0.5;
  ExpectRejected(p, "window_ms");
  p = {};
  p.tau_v_ms = INFINITY;
  ExpectRejected(p, "tau_v_ms");
  p = {};
  p.min_slope_per_ms = 0;
  ExpectRejected(p, "min_slope_per_ms");
}

TEST(LifParamsTest, RisingPeriodShorterThanInterspikeIntervalIsRejectedWithBothNumbers) {
  LifParams p;
  p.tau0_ms = 30;  // s* = 13.86 ms < 22 ms
  try {
    Validate(p);
    FAIL() << "accepted";
  } catch (const std::invalid_argument& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.rfind("tau0_ms: ", 0), 0u) << msg;
    EXPECT_NE(msg.find("13.86"), std::string::npos) << msg;
    EXPECT_NE(msg.find("22 ms"), std::string::npos) << msg;
  }
  // A faster input (larger i_dc) makes the same tau0 acceptable.
  p.i_dc = 200;
  EXPECT_NO_THROW(Validate(p));
}

TEST(LifParamsTest, VisitFieldsListsEveryFieldWithItsDefault) {
  LifParams p;
  int n = 0;
  VisitFields(p, [&](const char* name, double& field, const char* comment) {
    ++n;
    EXPECT_NE(std::string(comment), "");
    if (std::string(name) == "tau0_ms") {
      EXPECT_EQ(field, 150.0);
    }
    if (std::string(name) == "theta") {
      EXPECT_EQ(field, 2.0);
    }
    if (std::string(name) == "v_reset") {
      EXPECT_EQ(field, -5.0);
    }
    if (std::string(name) == "window_ms") {
      EXPECT_EQ(field, 560.0);
    }
  });
  EXPECT_EQ(n, 9);
}

}  // namespace
}  // namespace spikefly::snn
