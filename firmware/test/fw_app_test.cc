// PrepareAuth: the network-mode rules allegro-fw applies at start-up (--check-config included).
#include "fw_app.h"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <string>

namespace allegro {
namespace {

// the public test key of protocol/vectors/auth.json: bytes 0..31
// and an operator's key (id 2, auth.command_key_ids = {2}) after it
constexpr const char* kKeyLine =
    "1 000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f\n"
    "2 202122232425262728292a2b2c2d2e2f303132333435363738393a3b3c3d3e3f\n";

class PrepareAuthTest : public ::testing::Test {
 protected:
  void SetUp() override {
    char tmpl[] = "/tmp/fw_app_test.XXXXXX";
    ASSERT_NE(::mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
    key_file_ = dir_ + "/setpoint-keys";
  }
  void TearDown() override {
    ::unlink(key_file_.c_str());
    ::rmdir(dir_.c_str());
  }
  void WriteKeys(const std::string& text, mode_t mode) {
    std::ofstream(key_file_) << text;
    ASSERT_EQ(::chmod(key_file_.c_str(), mode), 0);
  }
  FirmwareConfig Config(const std::string& url, bool required) const {
    FirmwareConfig c;
    c.lcm.url = url;
    c.auth.required = required;
    c.auth.key_file = key_file_;
    c.auth.command_key_ids = {2};
    c.auth.hand_id = "right-0001";
    return c;
  }
  // the machine's routes, as PrepareAuth sees them: the group via lo (the rig, a PC set up by
  // allegro-can-setup) or via the LAN (a PC with a default route and nothing else)
  static RouteInfo ViaLo(const std::string&) { return {true, true, "lo"}; }
  static RouteInfo ViaLan(const std::string&) { return {true, false, "eth0"}; }
  static std::string ErrorOf(const FirmwareConfig& c, const RouteProbe& probe = ViaLo) {
    try {
      PrepareAuth(c, probe);
    } catch (const std::runtime_error& e) {
      return e.what();
    }
    return "";
  }
  std::string dir_, key_file_;
};

TEST_F(PrepareAuthTest, LocalUrlNeedsNoKeys) {
  EXPECT_TRUE(PrepareAuth(Config("udpm://239.255.76.67:7667?ttl=0", false), ViaLo).empty());
  EXPECT_TRUE(PrepareAuth(Config("memq://", false), ViaLan).empty());
}

TEST_F(PrepareAuthTest, LocalUrlWhoseGroupRoutesViaTheLanIsRefused) {
  const std::string e = ErrorOf(Config("udpm://239.255.76.68:7667?ttl=0", false), ViaLan);
  EXPECT_NE(e.find("239.255.76.68 routes via eth0, not lo"), std::string::npos) << e;
  EXPECT_NE(e.find("ip route replace 239.255.76.68/32 dev lo"), std::string::npos) << e;
  EXPECT_NE(ErrorOf(Config("", false),
                    [](const std::string&) {
                      return RouteInfo{false, false, "no route"};
                    })
                .find("239.255.76.67 has no route"),
            std::string::npos);
  // with authentication a LAN route is network mode, and allowed
  WriteKeys(kKeyLine, 0600);
  EXPECT_EQ(ErrorOf(Config("udpm://239.255.76.67:7667?ttl=0", true), ViaLan), "");
}

TEST_F(PrepareAuthTest, NetworkUrlWithoutAuthIsRefused) {
  const std::string e = ErrorOf(Config("udpm://239.255.76.67:7667?ttl=1", false));
  EXPECT_NE(e.find("auth.required"), std::string::npos) << e;
  EXPECT_NE(e.find("ttl=1"), std::string::npos) << e;
}

TEST_F(PrepareAuthTest, NetworkUrlWithKeysIsAccepted) {
  WriteKeys(kKeyLine, 0640);
  const auto keys = PrepareAuth(Config("udpm://239.255.76.67:7667?ttl=1", true), ViaLan);
  ASSERT_EQ(keys.size(), 2u);
  EXPECT_EQ(keys[0].key_id, 1u);
  EXPECT_EQ(keys[0].secret.size(), 32u);
}

TEST_F(PrepareAuthTest, KeyFileIsCheckedOnTheOpenedFile) {
  WriteKeys(kKeyLine, 0660);  // group-writable: any member could swap the keys
  std::string e = ErrorOf(Config("memq://", true));
  EXPECT_NE(e.find("writable by group or others (mode 0660)"), std::string::npos) << e;
  WriteKeys(kKeyLine, 0600);
  const std::string link = dir_ + "/link";
  ASSERT_EQ(::symlink(key_file_.c_str(), link.c_str()), 0);
  FirmwareConfig c = Config("memq://", true);
  c.auth.key_file = link;
  e = ErrorOf(c);
  ::unlink(link.c_str());
  EXPECT_NE(e.find("symbolic link"), std::string::npos) << e;
  c.auth.key_file = dir_;  // a directory
  e = ErrorOf(c);
  EXPECT_NE(e.find("is not a regular file"), std::string::npos) << e;
  EXPECT_EQ(ErrorOf(Config("memq://", true)), "");
}

TEST_F(PrepareAuthTest, KeysHaveRoles) {
  WriteKeys(kKeyLine, 0600);
  FirmwareConfig c = Config("memq://", true);
  c.auth.command_key_ids = {};
  EXPECT_NE(ErrorOf(c).find("auth.command_key_ids is not set"), std::string::npos) << ErrorOf(c);
  c.auth.command_key_ids = {1, 2};
  EXPECT_NE(ErrorOf(c).find("none is left to sign setpoints"), std::string::npos) << ErrorOf(c);
  c.auth.command_key_ids = {7};
  EXPECT_NE(ErrorOf(c).find("names key 7, which the key file does not hold"), std::string::npos) << ErrorOf(c);
  c.auth.command_key_ids = {2};
  EXPECT_EQ(ErrorOf(c), "");
}

// the firmware's own key (signs state and status) has a role of its own
TEST_F(PrepareAuthTest, FeedbackKeyHasARoleOfItsOwn) {
  WriteKeys(kKeyLine, 0600);
  FirmwareConfig c = Config("memq://", true);
  c.auth.feedback_key_id = 1;  // the planner's only key: none left for setpoints
  EXPECT_NE(ErrorOf(c).find("none is left to sign setpoints"), std::string::npos) << ErrorOf(c);
  WriteKeys(std::string(kKeyLine) + "3 404142434445464748494a4b4c4d4e4f505152535455565758595a5b5c5d5e5f\n", 0600);
  c.auth.feedback_key_id = 9;
  EXPECT_NE(ErrorOf(c).find("auth.feedback_key_id names key 9"), std::string::npos) << ErrorOf(c);
  c.auth.feedback_key_id = 2;
  EXPECT_NE(ErrorOf(c).find("also in auth.command_key_ids"), std::string::npos) << ErrorOf(c);
  c.auth.feedback_key_id = 3;
  EXPECT_EQ(ErrorOf(c), "");
}

TEST_F(PrepareAuthTest, NetworkModeNeedsAHandId) {
  WriteKeys(kKeyLine, 0600);
  FirmwareConfig c = Config("memq://", true);
  for (const std::string& bad : {std::string(), std::string("right 0001"), std::string(33, 'h')}) {
    c.auth.hand_id = bad;
    EXPECT_NE(ErrorOf(c).find("auth.hand_id"), std::string::npos) << bad << ": " << ErrorOf(c);
  }
  c.auth.hand_id = std::string(32, 'h');
  EXPECT_EQ(ErrorOf(c), "");
  c.auth.signed_control_channel = c.auth.signed_setpoint_channel;
  EXPECT_NE(ErrorOf(c).find("must differ"), std::string::npos) << ErrorOf(c);
  // local mode needs none
  EXPECT_EQ(ErrorOf(Config("memq://", false)), "");
}

TEST_F(PrepareAuthTest, BadKeyFilesNameTheFile) {
  EXPECT_NE(ErrorOf(Config("memq://", true)).find(key_file_), std::string::npos);  // missing
  WriteKeys(kKeyLine, 0644);
  const std::string readable = ErrorOf(Config("memq://", true));
  EXPECT_NE(readable.find("readable by others"), std::string::npos) << readable;
  EXPECT_NE(readable.find(key_file_), std::string::npos);
  WriteKeys("1 00ff\n", 0600);  // too short a key
  EXPECT_NE(ErrorOf(Config("memq://", true)).find(key_file_), std::string::npos);
  WriteKeys("# no keys\n", 0600);
  EXPECT_NE(ErrorOf(Config("memq://", true)).find(key_file_), std::string::npos);
}

}  // namespace
}  // namespace allegro
