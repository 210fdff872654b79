// Reading the hand model file: every error names the file or the key and what is wrong.
#include "hand_model_file.h"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>

namespace allegro {
namespace {

std::string DefaultText() {
  std::ifstream in(ALLEGRO_CONFIG_DIR "/allegro_v4_right.model.toml");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string ErrorOf(const std::string& text) {
  try {
    ParseHandModel(text, "m.toml");
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

std::string Replace(std::string s, const std::string& from, const std::string& to) {
  const auto p = s.find(from);
  EXPECT_NE(p, std::string::npos) << from;
  if (p != std::string::npos) s.replace(p, from.size(), to);
  return s;
}

TEST(HandModelFile, ErrorsNameTheKey) {
  const std::string t = DefaultText();
  EXPECT_NE(
      ErrorOf(Replace(t, "format = \"allegro-hand-model/1\"", "format = \"allegro-hand-model/9\"")).find("format"),
      std::string::npos);
  EXPECT_NE(ErrorOf(Replace(t, "axis = [0, 0, 1]", "axis = [0, 0, 2]")).find("fingers[0].joints[0].axis"),
            std::string::npos);
  EXPECT_NE(ErrorOf(Replace(t, "quat_wxyz = [1, 0, 0, 0]", "quat_wxyz = [1, 1, 0, 0]")).find("quat_wxyz"),
            std::string::npos);
  EXPECT_NE(ErrorOf(Replace(t, "xyz_m = [0, 0, 0.0164]", "xyz_m = [0, 0.0164]")).find("expected 3 numbers"),
            std::string::npos);
  EXPECT_NE(ErrorOf(Replace(t, "lower_rad = -0.47", "lowr_rad = -0.47")).find("unknown key"), std::string::npos);
  EXPECT_NE(ErrorOf(Replace(t, "mass_kg = 0.00723201635", "mass_kg = -1")).find("mass_kg"), std::string::npos);
  EXPECT_NE(ErrorOf(Replace(t, "upper_rad = 0.47", "upper_rad = -0.5")).find("below upper_rad"), std::string::npos);
  EXPECT_NE(ErrorOf(t.substr(0, t.find("[[fingers]]", t.find("name = \"ring\"") - 30))).find("expected 4 fingers"),
            std::string::npos);
  EXPECT_NE(ErrorOf("format = ").find("TOML syntax error"), std::string::npos);
  EXPECT_EQ(ErrorOf(t), "");
}

TEST(HandModelFile, MissingFileIsAClearError) {
  EXPECT_THROW(ReadHandModel("/nonexistent/model.toml"), std::runtime_error);
}

}  // namespace
}  // namespace allegro
