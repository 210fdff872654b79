#include "toml_helpers.h"

#include <cmath>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace allegro::toml_helpers {

toml::table ParseToml(std::string_view text, const std::string& origin) {
  try {
    return toml::parse(text, origin);
  } catch (const toml::parse_error& e) {
    std::ostringstream os;
    os << origin << ": TOML syntax error at line " << e.source().begin.line << ": " << e.description();
    throw std::runtime_error(os.str());
  }
}

std::string ReadTextFile(const std::string& path, const std::string& what) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open " + what);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void Fail(const std::string& origin, const std::string& key, const std::string& what) {
  throw std::runtime_error(origin + ": " + key + ": " + what);
}

namespace {

std::optional<double> AsNumber(const toml::node& n) {
  if (auto v = n.value_exact<double>()) return *v;
  if (auto i = n.value_exact<std::int64_t>()) return static_cast<double>(*i);
  return std::nullopt;
}

}  // namespace

std::optional<double> GetOptionalDouble(const toml::table& t, const std::string& key, const std::string& origin,
                                        const std::string& prefix) {
  const toml::node* n = t.get(key);
  if (n == nullptr) return std::nullopt;
  auto v = AsNumber(*n);
  if (!v) Fail(origin, prefix + key, "expected a number");
  if (!std::isfinite(*v)) Fail(origin, prefix + key, "must be finite");
  return v;
}

double GetDouble(const toml::table& t, const std::string& key, const std::string& origin, const std::string& prefix) {
  auto v = GetOptionalDouble(t, key, origin, prefix);
  if (!v) Fail(origin, prefix + key, "missing");
  return *v;
}

std::optional<std::int64_t> GetOptionalInt(const toml::table& t, const std::string& key, const std::string& origin,
                                           const std::string& prefix) {
  const toml::node* n = t.get(key);
  if (n == nullptr) return std::nullopt;
  auto v = n->value_exact<std::int64_t>();
  if (!v) Fail(origin, prefix + key, "expected an integer");
  return v;
}

std::optional<std::string> GetOptionalString(const toml::table& t, const std::string& key, const std::string& origin,
                                             const std::string& prefix) {
  const toml::node* n = t.get(key);
  if (n == nullptr) return std::nullopt;
  auto v = n->value_exact<std::string>();
  if (!v) Fail(origin, prefix + key, "expected a string");
  return v;
}

std::optional<bool> GetOptionalBool(const toml::table& t, const std::string& key, const std::string& origin,
                                    const std::string& prefix) {
  const toml::node* n = t.get(key);
  if (n == nullptr) return std::nullopt;
  auto v = n->value_exact<bool>();
  if (!v) Fail(origin, prefix + key, "expected true or false");
  return v;
}

template <int N>
std::optional<Eigen::Matrix<double, N, 1>> GetOptionalVector(const toml::table& t, const std::string& key,
                                                             const std::string& origin, const std::string& prefix) {
  const toml::node* n = t.get(key);
  if (n == nullptr) return std::nullopt;
  const toml::array* a = n->as_array();
  if (a == nullptr) Fail(origin, prefix + key, "expected an array of " + std::to_string(N) + " numbers");
  if (static_cast<int>(a->size()) != N) {
    Fail(origin, prefix + key, "expected " + std::to_string(N) + " numbers, got " + std::to_string(a->size()));
  }
  Eigen::Matrix<double, N, 1> out;
  for (int i = 0; i < N; ++i) {
    auto v = AsNumber(*a->get(static_cast<std::size_t>(i)));
    if (!v) Fail(origin, prefix + key + "[" + std::to_string(i) + "]", "expected a number");
    if (!std::isfinite(*v)) Fail(origin, prefix + key + "[" + std::to_string(i) + "]", "must be finite");
    out(i) = *v;
  }
  return out;
}

template <int N>
Eigen::Matrix<double, N, 1> GetVector(const toml::table& t, const std::string& key, const std::string& origin,
                                      const std::string& prefix) {
  auto v = GetOptionalVector<N>(t, key, origin, prefix);
  if (!v) Fail(origin, prefix + key, "missing");
  return *v;
}

template Eigen::Matrix<double, 3, 1> GetVector<3>(const toml::table&, const std::string&, const std::string&,
                                                  const std::string&);
template Eigen::Matrix<double, 4, 1> GetVector<4>(const toml::table&, const std::string&, const std::string&,
                                                  const std::string&);
template Eigen::Matrix<double, 16, 1> GetVector<16>(const toml::table&, const std::string&, const std::string&,
                                                    const std::string&);
template std::optional<Eigen::Matrix<double, 3, 1>> GetOptionalVector<3>(const toml::table&, const std::string&,
                                                                         const std::string&, const std::string&);
template std::optional<Eigen::Matrix<double, 4, 1>> GetOptionalVector<4>(const toml::table&, const std::string&,
                                                                         const std::string&, const std::string&);
template std::optional<Eigen::Matrix<double, 16, 1>> GetOptionalVector<16>(const toml::table&, const std::string&,
                                                                           const std::string&, const std::string&);

void CheckKnownKeys(const toml::table& t, std::initializer_list<std::string_view> allowed, const std::string& origin,
                    const std::string& prefix) {
  for (const auto& [k, v] : t) {
    bool known = false;
    for (auto a : allowed) known = known || (k.str() == a);
    if (!known) Fail(origin, prefix + std::string(k.str()), "unknown key (typo?)");
  }
}

}  // namespace allegro::toml_helpers
