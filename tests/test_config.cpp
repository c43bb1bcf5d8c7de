// Config: typed JSON access with errors naming the key path.
#include <gtest/gtest.h>

#include "bpc/core/config.hpp"
#include "golden.hpp"

using namespace bpc;

TEST(Config, TypedAccessAndErrors) {
  const Config c = Config::parse(R"({"d_model": 256, "eps": 1e-5, "name": "vae", "decoder": true,
                                    "sizes": [1, 2, 3], "denoiser": {"n_layers": 9}})", "config.json");
  EXPECT_EQ(c.at_int("d_model"), 256);
  EXPECT_DOUBLE_EQ(c.at_float("eps"), 1e-5);
  EXPECT_DOUBLE_EQ(c.at_float("d_model"), 256.0);
  EXPECT_EQ(c.at_string("name"), "vae");
  EXPECT_TRUE(c.at_bool("decoder"));
  EXPECT_EQ(c.at_ints("sizes"), (std::vector<std::int64_t>{1, 2, 3}));
  EXPECT_EQ(c.sub("denoiser").at_int("n_layers"), 9);
  EXPECT_EQ(c.int_or("missing", 4), 4);
  try {
    c.sub("denoiser").at_int("d_model");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("config 'config.json': denoiser.d_model: missing"), std::string::npos) << e.what();
  }
  try {
    c.at_int("name");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("name: expected an integer, got \"vae\""), std::string::npos) << e.what();
  }
  EXPECT_THROW(c.at_int("eps"), Error);
  EXPECT_THROW(Config::parse("{bad json", "x.json"), Error);
  EXPECT_THROW(Config::load("/nonexistent.json"), Error);
}

// Issue #12: integers are range-checked as int64 before they become an int (2^40 + 1 used to load as 1).
TEST(Config, IntegerRanges) {
  const Config c = Config::parse(R"({"v": 1099511627777, "s": 1000, "neg": -3, "huge": 18446744073709551615,
                                    "list": [1, 18446744073709551615]})", "model.json");
  auto err = [](auto&& f) { return test::error_message(f); };
  EXPECT_EQ(c.at_int("v"), 1099511627777LL);
  EXPECT_NE(err([&] { c.at_int_in("v", 1, 100); }).find("config 'model.json': v: 1099511627777 is outside [1, 100]"),
            std::string::npos);
  EXPECT_EQ(c.at_int_in("s", 1, 100000), 1000);
  EXPECT_EQ(c.int_in_or("missing", 7, 1, 10), 7);
  EXPECT_NE(err([&] { c.int_in_or("neg", 7, 0, 10); }).find("neg: -3 is outside [0, 10]"), std::string::npos);
  EXPECT_NE(err([&] { c.at_int("huge"); }).find("huge: integer 18446744073709551615 is too large"), std::string::npos);
  EXPECT_NE(err([&] { c.at_ints("list"); }).find("expected an array of integers"), std::string::npos);
}
