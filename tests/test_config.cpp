// Config: typed JSON access with errors naming the key path.
#include <gtest/gtest.h>

#include "bpc/core/config.hpp"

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
