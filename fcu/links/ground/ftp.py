"""MAVLink FTP, refused at once (DESIGN 5: what PX4-only requests we do not serve).

FTP is not offered (no MAV_PROTOCOL_CAPABILITY_FTP), but MAVProxy and QGC try it for the
parameter file anyway: a NAK at once (FileNotFound for an open, UnknownCommand for anything
else; resets and terminates are ACKed) lets them fall back to PARAM_REQUEST_LIST instead of
timing out.
"""

from __future__ import annotations

# opcodes and errors of the MAVLink FTP protocol page
FTP_TERMINATE, FTP_RESET, FTP_OPEN_RO, FTP_OPEN_RW = 1, 2, 4, 11
FTP_ACK, FTP_NAK = 128, 129
FTP_ERR_UNKNOWN, FTP_ERR_NOT_FOUND = 7, 10
FTP_PAYLOAD_LEN = 251


def ftp_reply(request: bytes) -> bytes:
    """The FTP payload answering ``request`` (the FILE_TRANSFER_PROTOCOL payload bytes)."""
    seq, session, opcode = int.from_bytes(request[0:2], "little"), request[2], request[3]
    if opcode in (FTP_TERMINATE, FTP_RESET):
        reply, size, data = FTP_ACK, 0, b""
    else:
        reply, size = FTP_NAK, 1
        data = bytes([FTP_ERR_NOT_FOUND if opcode in (FTP_OPEN_RO, FTP_OPEN_RW) else FTP_ERR_UNKNOWN])
    header = ((seq + 1) & 0xFFFF).to_bytes(2, "little") + bytes([session, reply, size, opcode, 0, 0]) + request[8:12]
    return (header + data).ljust(FTP_PAYLOAD_LEN, b"\0")


class FtpProtocol:
    def __init__(self, link) -> None:
        self.link = link

    def handle_file_transfer_protocol(self, msg, addr) -> list[bytes]:
        link = self.link
        if msg.target_system not in (0, link.system_id) or msg.target_component not in (0, link.component_id):
            link.stats.rejected += 1
            return []
        mav = link.codec.mav
        payload = list(ftp_reply(bytes(msg.payload)))
        return [mav.file_transfer_protocol_encode(0, msg.get_srcSystem(), msg.get_srcComponent(), payload).pack(mav)]
