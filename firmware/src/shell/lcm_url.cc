#include "lcm_url.h"

namespace allegro {

std::string EffectiveLcmUrl(std::string_view flag, const char* env_value, std::string_view configured) {
  if (!flag.empty()) return std::string(flag);
  if (env_value != nullptr && *env_value != '\0') return std::string(env_value);
  return std::string(configured);
}

}  // namespace allegro
