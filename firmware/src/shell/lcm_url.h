// Which LCM URL allegro-fw opens, in the order every program of the project uses
// (protocol/python/allegro_protocol/lcm_url.py): --lcm-url, then LCM_DEFAULT_URL (LCM's own
// variable), then lcm.url of the configuration file. The result is explicit, so that the
// authentication check (PrepareAuth) sees the URL that runs, not liblcm's later fallback.
#pragma once

#include <string>
#include <string_view>

namespace allegro {

inline constexpr const char* kLcmUrlEnv = "LCM_DEFAULT_URL";

/// `flag` if not empty, else `env_value` if not null and not empty, else `configured`.
std::string EffectiveLcmUrl(std::string_view flag, const char* env_value, std::string_view configured);

}  // namespace allegro
