// Small typed accessors over toml++ with error messages that name the file and the key.
// Used only at start-up (configuration and model files), never in the real-time path.
#pragma once

#include <toml++/toml.h>
#include <Eigen/Core>
#include <array>
#include <optional>
#include <string>

namespace allegro::toml_helpers {

/// Parses TOML text; a syntax error throws std::runtime_error("<origin>: TOML syntax error at line N: ...").
toml::table ParseToml(std::string_view text, const std::string& origin);
/// Whole file as text; throws std::runtime_error("<path>: cannot open <what>").
std::string ReadTextFile(const std::string& path, const std::string& what);

/// Throws std::runtime_error("<origin>: <key>: <what>").
[[noreturn]] void Fail(const std::string& origin, const std::string& key, const std::string& what);

/// Required / optional number (integers are accepted where a float is expected).
double GetDouble(const toml::table& t, const std::string& key, const std::string& origin,
                 const std::string& prefix = "");
std::optional<double> GetOptionalDouble(const toml::table& t, const std::string& key, const std::string& origin,
                                        const std::string& prefix = "");
std::optional<std::int64_t> GetOptionalInt(const toml::table& t, const std::string& key, const std::string& origin,
                                           const std::string& prefix = "");
std::optional<std::string> GetOptionalString(const toml::table& t, const std::string& key, const std::string& origin,
                                             const std::string& prefix = "");
std::optional<bool> GetOptionalBool(const toml::table& t, const std::string& key, const std::string& origin,
                                    const std::string& prefix = "");

/// Array of exactly N numbers.
template <int N>
Eigen::Matrix<double, N, 1> GetVector(const toml::table& t, const std::string& key, const std::string& origin,
                                      const std::string& prefix = "");
template <int N>
std::optional<Eigen::Matrix<double, N, 1>> GetOptionalVector(const toml::table& t, const std::string& key,
                                                             const std::string& origin, const std::string& prefix = "");

/// Rejects keys of `t` that are not in `allowed` (catches typos in hand-written files).
void CheckKnownKeys(const toml::table& t, std::initializer_list<std::string_view> allowed, const std::string& origin,
                    const std::string& prefix = "");

}  // namespace allegro::toml_helpers
