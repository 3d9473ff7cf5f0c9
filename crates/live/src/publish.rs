//! The command stream on the network: a UDP publisher on a local address
//! that robot-side processes subscribe to.
//!
//! Why UDP: a control loop wants the newest command now, not a retransmitted
//! old one, so the loss-tolerant datagram is the usual carrier of joint
//! commands between processes (Unitree's SDK and the ros2_control UDP
//! hardware interfaces speak it); it needs no broker and no dependency, and
//! a ROS 2 node or a zenoh bridge relays it in a few lines. Each datagram
//! is one message of the stream, the same JSON as a line of its stdout.
//!
//! Subscribing: send any datagram to the publisher's address; from then on
//! every message comes to the address it came from, the stream's `start`
//! message first (so a late subscriber learns the joint names). A datagram
//! reading `bye` unsubscribes. At most [`MAX_SUBSCRIBERS`] at a time.

use std::io::ErrorKind;
use std::net::{SocketAddr, UdpSocket};

/// Subscribers served at once; later ones are ignored (and logged).
pub const MAX_SUBSCRIBERS: usize = 16;

/// Largest message sent whole; a larger end message is cut to its counts.
pub const MAX_DATAGRAM: usize = 60_000;

pub struct Publisher {
    socket: UdpSocket,
    subscribers: Vec<SocketAddr>,
    start: Option<Vec<u8>>,
}

impl Publisher {
    /// Binds `address` (e.g. 127.0.0.1:7870).
    pub fn bind(address: SocketAddr) -> std::io::Result<Publisher> {
        let socket = UdpSocket::bind(address)?;
        socket.set_nonblocking(true)?;
        Ok(Publisher {
            socket,
            subscribers: Vec::new(),
            start: None,
        })
    }

    /// The bound address (the port chosen when 0 was asked for).
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Subscribers now.
    pub fn subscribers(&self) -> usize {
        self.subscribers.len()
    }

    /// Takes the subscriptions that have arrived.
    fn poll(&mut self) {
        let mut buffer = [0u8; 64];
        loop {
            match self.socket.recv_from(&mut buffer) {
                Ok((n, from)) => {
                    if &buffer[..n] == b"bye" {
                        self.subscribers.retain(|s| *s != from);
                    } else if !self.subscribers.contains(&from) {
                        if self.subscribers.len() >= MAX_SUBSCRIBERS {
                            log::warn!("{from}: not subscribed ({MAX_SUBSCRIBERS} already are)");
                            continue;
                        }
                        log::info!("{from} subscribed");
                        if let Some(start) = &self.start {
                            let _ = self.socket.send_to(start, from);
                        }
                        self.subscribers.push(from);
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => return,
                // A port unreachable reported for an earlier send, and the like.
                Err(_) => continue,
            }
        }
    }

    /// Sends `message` to every subscriber. `start` marks the stream's
    /// start message, which later subscribers get first.
    pub fn send(&mut self, message: &[u8], start: bool) {
        // Subscriptions first: one taken now gets this message once.
        self.poll();
        if start {
            self.start = Some(message.to_vec());
        }
        for to in &self.subscribers {
            // A subscriber that went away costs a lost datagram, nothing else.
            let _ = self.socket.send_to(message, to);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn a_subscriber_gets_the_start_then_every_message_until_it_leaves() {
        let mut publisher = Publisher::bind("127.0.0.1:0".parse().unwrap()).unwrap();
        let at = publisher.local_addr().unwrap();
        publisher.send(b"start", true);
        let subscriber = UdpSocket::bind("127.0.0.1:0").unwrap();
        subscriber
            .set_read_timeout(Some(Duration::from_secs(5)))
            .unwrap();
        subscriber.send_to(b"subscribe", at).unwrap();
        // The subscription is read before the next message goes out.
        std::thread::sleep(Duration::from_millis(50));
        publisher.send(b"tick 1", false);
        let mut buffer = [0u8; 64];
        let mut next = || {
            let (n, _) = subscriber.recv_from(&mut buffer).unwrap();
            String::from_utf8(buffer[..n].to_vec()).unwrap()
        };
        assert_eq!(next(), "start");
        assert_eq!(next(), "tick 1");
        assert_eq!(publisher.subscribers(), 1);
        subscriber.send_to(b"bye", at).unwrap();
        std::thread::sleep(Duration::from_millis(50));
        publisher.send(b"tick 2", false);
        assert_eq!(publisher.subscribers(), 0);
    }
}
