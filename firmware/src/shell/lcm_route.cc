#include "lcm_route.h"

#include <arpa/inet.h>
#include <linux/netlink.h>
#include <linux/rtnetlink.h>
#include <net/if.h>
#include <netinet/in.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace allegro {

std::optional<std::string> UdpmGroup(std::string_view url) {
  if (url.empty()) return std::string(kLcmDefaultGroup);
  constexpr std::string_view kScheme = "udpm://";
  if (!url.starts_with(kScheme)) return std::nullopt;
  std::string_view rest = url.substr(kScheme.size());
  rest = rest.substr(0, rest.find_first_of(":?"));
  return rest.empty() ? std::string(kLcmDefaultGroup) : std::string(rest);
}

namespace {

// closes the descriptor on every return path
struct Fd {
  int fd;
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
};

// the output interface index of the kernel's route to `dst` (RTM_GETROUTE), or -1 with *error
int RouteInterface(in_addr dst, std::string* error) {
  const Fd nl{::socket(AF_NETLINK, SOCK_RAW | SOCK_CLOEXEC, NETLINK_ROUTE)};
  if (nl.fd < 0) {
    *error = std::string("netlink socket: ") + std::strerror(errno);
    return -1;
  }
  struct {
    nlmsghdr nh;
    rtmsg rt;
    char attrs[RTA_SPACE(sizeof(in_addr))];
  } req{};
  req.nh.nlmsg_len = NLMSG_LENGTH(sizeof(rtmsg)) + RTA_SPACE(sizeof(in_addr));
  req.nh.nlmsg_type = RTM_GETROUTE;
  req.nh.nlmsg_flags = NLM_F_REQUEST;
  req.nh.nlmsg_seq = 1;
  req.rt.rtm_family = AF_INET;
  req.rt.rtm_dst_len = 32;
  auto* rta = reinterpret_cast<rtattr*>(req.attrs);
  rta->rta_type = RTA_DST;
  rta->rta_len = RTA_LENGTH(sizeof(in_addr));
  std::memcpy(RTA_DATA(rta), &dst, sizeof(dst));
  if (::send(nl.fd, &req, req.nh.nlmsg_len, 0) < 0) {
    *error = std::string("netlink send: ") + std::strerror(errno);
    return -1;
  }
  alignas(nlmsghdr) char buf[8192];
  const ssize_t n = ::recv(nl.fd, buf, sizeof(buf), 0);
  if (n < 0) {
    *error = std::string("netlink recv: ") + std::strerror(errno);
    return -1;
  }
  int len = static_cast<int>(n);
  for (auto* nh = reinterpret_cast<nlmsghdr*>(buf); NLMSG_OK(nh, static_cast<unsigned>(len));
       nh = NLMSG_NEXT(nh, len)) {
    if (nh->nlmsg_type == NLMSG_ERROR) {
      const auto* e = static_cast<const nlmsgerr*>(NLMSG_DATA(nh));
      *error = std::string("no route: ") + std::strerror(-e->error);
      return -1;
    }
    if (nh->nlmsg_type != RTM_NEWROUTE) continue;
    auto* rt = static_cast<rtmsg*>(NLMSG_DATA(nh));
    int attr_len = static_cast<int>(RTM_PAYLOAD(nh));
    for (rtattr* a = RTM_RTA(rt); RTA_OK(a, attr_len); a = RTA_NEXT(a, attr_len)) {
      if (a->rta_type == RTA_OIF) {
        int oif = 0;
        std::memcpy(&oif, RTA_DATA(a), sizeof(oif));
        return oif;
      }
    }
  }
  *error = "the kernel's route names no output interface";
  return -1;
}

}  // namespace

RouteInfo ProbeRoute(const std::string& ipv4) {
  RouteInfo info;
  in_addr dst{};
  if (inet_pton(AF_INET, ipv4.c_str(), &dst) != 1) {
    info.source = "'" + ipv4 + "' is not an IPv4 address";
    return info;
  }
  const int oif = RouteInterface(dst, &info.source);
  if (oif < 0) return info;
  char name[IF_NAMESIZE] = {};
  if (if_indextoname(static_cast<unsigned>(oif), name) == nullptr) {
    info.source = "interface " + std::to_string(oif) + ": " + std::strerror(errno);
    return info;
  }
  const Fd s{::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0)};
  ifreq ifr{};
  std::memcpy(ifr.ifr_name, name, sizeof(name));  // both IF_NAMESIZE, NUL-terminated by if_indextoname
  if (s.fd < 0 || ::ioctl(s.fd, SIOCGIFFLAGS, &ifr) != 0) {
    info.source = std::string(name) + ": " + std::strerror(errno);
    return info;
  }
  info.found = true;
  info.source = name;
  info.via_loopback = (ifr.ifr_flags & IFF_LOOPBACK) != 0;
  return info;
}

}  // namespace allegro
