"""``python tests/app/half_open.py HOST PORT N HOLD``: open N connections, each sending half a
request head (no blank line after the headers), and hold them HOLD seconds; prints one line
when all are open. A process holds at most its open-files limit, so tests run several."""
import resource
import socket
import sys
import time


def main() -> None:
    host, port, n, hold = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
    _, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    resource.setrlimit(resource.RLIMIT_NOFILE, (hard, hard))
    held, refused, start = [], 0, time.monotonic()
    for _ in range(n):
        sock = socket.socket()
        sock.settimeout(10)
        try:
            sock.connect((host, port))
            sock.send(b"GET /api/v1/health HTTP/1.1\r\nHost: x\r\n")
            held.append(sock)
        except OSError:
            refused += 1
            sock.close()
    print(f"{len(held)} half-sent heads, {refused} refused, {time.monotonic() - start:.1f} s", flush=True)
    time.sleep(hold)


if __name__ == "__main__":
    main()
