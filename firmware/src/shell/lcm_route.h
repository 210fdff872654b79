// Where LCM udpm traffic goes on this machine. ttl=0 only limits what LCM sends: the receiver
// joins its multicast group on the interface the kernel's route to the group picks, so on a PC
// with a default route the group is joined on the LAN NIC and any host there can publish to it.
// "Local only" is true only when the group routes via the loopback interface.
#pragma once

#include <optional>
#include <string>
#include <string_view>

namespace allegro {

/// LCM's default udpm group (lcm's LCM_DEFAULT_URL when nothing is given).
inline constexpr std::string_view kLcmDefaultGroup = "239.255.76.67";

/// The IPv4 multicast group of a udpm url ("udpm://239.255.76.67:7667?ttl=0" -> its address; "" or
/// "udpm://" without an address -> LCM's default group); nullopt for the other providers.
std::optional<std::string> UdpmGroup(std::string_view url);

/// How this machine (its network namespace) routes to an IPv4 address: the kernel's own route
/// lookup (rtnetlink RTM_GETROUTE, as `ip route get` does), its output interface, and whether
/// that interface is a loopback one (IFF_LOOPBACK: traffic stays on this machine).
struct RouteInfo {
  bool found = false;         ///< a route exists
  bool via_loopback = false;  ///< the route's interface is a loopback interface
  std::string source;         ///< the route's interface name, or the error text when !found
};
RouteInfo ProbeRoute(const std::string& ipv4);

}  // namespace allegro
