#include "can_socket.h"

#include <errno.h>
#include <fcntl.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <sys/socket.h>
#include <unistd.h>

#include <array>
#include <cstring>
#include <stdexcept>

namespace allegro {

namespace {

[[noreturn]] void Fail(const std::string& interface, const std::string& step) {
  throw std::runtime_error("CAN " + interface + ": " + step + ": " + std::strerror(errno));
}

// every message the hand sends (allegro_v4_can.md): data frames of our device ID only
constexpr std::array<std::uint16_t, 12> kReplyMsgIds = {
    can::msg::kPosition,    can::msg::kPosition + 1,    can::msg::kPosition + 2,    can::msg::kPosition + 3,
    can::msg::kTemperature, can::msg::kTemperature + 1, can::msg::kTemperature + 2, can::msg::kTemperature + 3,
    can::msg::kInformation, can::msg::kSerial,          can::msg::kStatus,          can::msg::kImu,
};

}  // namespace

std::uint32_t BusOffErrorClasses() { return CAN_ERR_BUSOFF | CAN_ERR_RESTARTED; }

std::uint32_t SubscribedErrorClasses() {
  // every class, BUSERROR and LOSTARB included: they are counted (a BUSERROR flood is bounded by
  // the loop's per-wake receive limit, so it cannot starve the status or the watchdog feed)
  return CAN_ERR_TX_TIMEOUT | CAN_ERR_LOSTARB | CAN_ERR_CRTL | CAN_ERR_PROT | CAN_ERR_TRX | CAN_ERR_ACK |
         CAN_ERR_BUSOFF | CAN_ERR_BUSERROR | CAN_ERR_RESTARTED;
}

std::uint32_t BusErrorClass() { return CAN_ERR_BUSERROR; }
std::uint32_t LostArbitrationClass() { return CAN_ERR_LOSTARB; }
std::uint32_t ProtocolErrorClass() { return CAN_ERR_PROT; }

CanSocket::CanSocket(const std::string& interface, std::uint8_t device_id) : interface_(interface) {
  if (interface.size() >= IFNAMSIZ) {
    errno = ENAMETOOLONG;
    Fail(interface, "interface name");
  }
  fd_ = ::socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW);
  if (fd_ < 0) Fail(interface, "socket(PF_CAN) (is the can module loaded?)");
  try {
    // kernel filters: exact standard data-frame IDs; EFF and RTR in the mask so extended frames
    // and remote frames with the same bits do not match (kernel can.rst)
    std::array<can_filter, kReplyMsgIds.size()> filters{};
    for (std::size_t i = 0; i < kReplyMsgIds.size(); ++i) {
      filters[i].can_id = can::MakeCanId(kReplyMsgIds[i], device_id);
      filters[i].can_mask = CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG;
    }
    if (::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_FILTER, filters.data(), sizeof(filters)) != 0) {
      Fail(interface, "CAN_RAW_FILTER");
    }
    const can_err_mask_t err_mask = SubscribedErrorClasses();
    if (::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &err_mask, sizeof(err_mask)) != 0) {
      Fail(interface, "CAN_RAW_ERR_FILTER");
    }
    const int one = 1;
    if (::setsockopt(fd_, SOL_SOCKET, SO_RXQ_OVFL, &one, sizeof(one)) != 0) Fail(interface, "SO_RXQ_OVFL");
    // room for ~1 s of the hand's stream if the loop stalls; drops beyond that are counted
    const int rcvbuf = 256 * 1024;
    (void)::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof(rcvbuf));
    const unsigned int index = ::if_nametoindex(interface.c_str());
    if (index == 0) Fail(interface, "no such interface (ip link show " + interface + ")");
    sockaddr_can addr{};
    addr.can_family = AF_CAN;
    addr.can_ifindex = static_cast<int>(index);
    if (::bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) Fail(interface, "bind");
  } catch (...) {
    ::close(fd_);
    throw;
  }
}

CanSocket::~CanSocket() {
  if (fd_ >= 0) ::close(fd_);
}

RxResult CanSocket::Receive(can::Frame* frame, std::uint32_t* error_class) {
  can_frame raw{};
  iovec iov{&raw, sizeof(raw)};
  alignas(cmsghdr) char control[CMSG_SPACE(sizeof(std::uint32_t))];
  msghdr msg{};
  msg.msg_iov = &iov;
  msg.msg_iovlen = 1;
  msg.msg_control = control;
  msg.msg_controllen = sizeof(control);
  const ssize_t n = ::recvmsg(fd_, &msg, MSG_DONTWAIT);
  if (n < 0) {
    if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) return RxResult::kEmpty;
    last_errno_ = errno;
    return RxResult::kError;
  }
  for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
    if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SO_RXQ_OVFL) {
      std::memcpy(&rx_dropped_, CMSG_DATA(c), sizeof(rx_dropped_));
    }
  }
  if (n != static_cast<ssize_t>(sizeof(can_frame))) return RxResult::kMalformed;  // CAN FD frame
  if ((raw.can_id & CAN_ERR_FLAG) != 0) {
    *error_class = raw.can_id & CAN_ERR_MASK;
    return RxResult::kErrorFrame;
  }
  return can::FromSocketCan(raw, frame) == can::Status::kOk ? RxResult::kFrame : RxResult::kMalformed;
}

TxResult CanSocket::Send(const can::Frame& frame) {
  can_frame raw{};
  can::ToSocketCan(frame, &raw);
  const ssize_t n = ::send(fd_, &raw, sizeof(raw), MSG_DONTWAIT);
  if (n == static_cast<ssize_t>(sizeof(raw))) return TxResult::kOk;
  last_errno_ = n < 0 ? errno : EIO;
  if (n < 0 && (errno == ENOBUFS || errno == EAGAIN || errno == EWOULDBLOCK)) return TxResult::kBackpressure;
  return TxResult::kError;
}

}  // namespace allegro
