//! Workers and processes of a job, mapped onto timely's communication: one process with
//! `threads` workers, or `processes` processes that find each other through a hostfile (one
//! `host:port` per line, process `i` listens on line `i`).
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use timely::CommunicationConfig;
use timely::communication::AllocatorBuilder;
use timely::communication::allocator::ProcessBuilder;
use timely::communication::allocator::zero_copy::initialize::initialize_networking_from_sockets;

use crate::JobError;

/// Where this process stands in its job.
#[derive(Debug, Clone, PartialEq)]
pub struct Cluster {
    /// Worker threads in this process.
    pub threads: usize,
    /// Processes of the job.
    pub processes: usize,
    /// This process's index, `0..processes`.
    pub process: usize,
    /// One `host:port` per process; required with more than one process.
    pub hostfile: Option<PathBuf>,
    /// How long to wait for every process to connect before giving up (timely itself retries
    /// forever).
    pub connect_timeout: Duration,
}

impl Default for Cluster {
    fn default() -> Self {
        Self { threads: 1, processes: 1, process: 0, hostfile: None, connect_timeout: Duration::from_secs(120) }
    }
}

/// What timely needs to start this process's workers.
pub(crate) type Communication = (Vec<AllocatorBuilder>, Box<dyn std::any::Any + Send>);

impl Cluster {
    fn error(message: impl Into<String>) -> JobError {
        JobError::Cluster(message.into())
    }

    /// The addresses of the hostfile, checked line by line.
    pub fn addresses(&self) -> Result<Vec<String>, JobError> {
        let Some(file) = &self.hostfile else {
            return Err(Self::error(format!("{} processes need --hostfile", self.processes)));
        };
        let name = file.display().to_string();
        let text = std::fs::read_to_string(file).map_err(|source| JobError::Io { file: name.clone(), source })?;
        let mut addresses = Vec::new();
        for (line, raw) in text.lines().enumerate() {
            let entry = raw.trim();
            if entry.is_empty() || entry.starts_with('#') {
                continue;
            }
            let port = entry.rsplit_once(':').map(|(_, port)| port.parse::<u16>());
            if !matches!(port, Some(Ok(_))) {
                return Err(JobError::Job {
                    file: format!("{name}:{}", line + 1),
                    message: format!("'{entry}' is not host:port"),
                });
            }
            addresses.push(entry.to_string());
        }
        if addresses.len() < self.processes {
            return Err(JobError::Job {
                file: name,
                message: format!("{} addresses for {} processes", addresses.len(), self.processes),
            });
        }
        addresses.truncate(self.processes);
        Ok(addresses)
    }

    fn config(&self) -> Result<CommunicationConfig, JobError> {
        if self.threads == 0 || self.processes == 0 {
            return Err(Self::error("--threads and --processes must be at least 1"));
        }
        if self.process >= self.processes {
            return Err(Self::error(format!("--process {} is not below --processes {}", self.process, self.processes)));
        }
        Ok(match (self.processes, self.threads) {
            (1, 1) => CommunicationConfig::Thread,
            (1, threads) => CommunicationConfig::Process(threads),
            _ => CommunicationConfig::Cluster {
                threads: self.threads,
                process: self.process,
                addresses: self.addresses()?,
                report: false,
                zerocopy: false,
            },
        })
    }

    /// Workers of the job's processes on this host (this process's, times the processes the
    /// hostfile puts on the same host).
    fn workers_on_this_host(&self) -> usize {
        let host = |a: &str| {
            let h = a.rsplit_once(':').map_or(a, |(h, _)| h).to_string();
            if h == "localhost" || h.starts_with("127.") { "loopback".to_string() } else { h }
        };
        let here = match self.addresses() {
            Ok(addresses) if self.processes > 1 => {
                let mine = host(&addresses[self.process]);
                addresses.iter().filter(|a| host(a) == mine).count()
            }
            _ => 1,
        };
        self.threads * here
    }

    /// Logs a warning when the workers on this host, each computing with `threads_per_task`
    /// libtorch threads, want more threads than the host has cores (they would run, slower).
    pub fn warn_if_oversubscribed(&self, threads_per_task: usize) {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let wanted = self.workers_on_this_host() * threads_per_task;
        if wanted > cores {
            tracing::warn!(
                wanted,
                cores,
                "more compute threads than cores on this host: fewer workers would be faster"
            );
        }
    }

    /// Connects the processes (with a timeout) and returns timely's allocators.
    pub(crate) fn connect(&self) -> Result<Communication, JobError> {
        let config = self.config()?;
        let CommunicationConfig::Cluster { threads, process, addresses, .. } = config else {
            return config.try_build().map_err(Self::error);
        };
        // The sockets are made here rather than by timely, whose connection loops sleep a
        // whole second between tries on both sides: a second of every job's start.
        let sockets = connect_sockets(&addresses, process, self.connect_timeout).map_err(|e| match e {
            SocketError::TimedOut => self.timed_out(),
            SocketError::Io(e) => Self::error(format!("process {process}: {e}")),
        })?;
        let hooks = timely::communication::Hooks::default();
        let local = ProcessBuilder::new_typed_vector(threads, hooks.refill.clone(), hooks.spill.clone());
        let (builders, guard) = initialize_networking_from_sockets(local, sockets, process, threads, hooks)
            .map_err(|e| Self::error(format!("process {process}: failed to initialize networking: {e}")))?;
        Ok((builders.into_iter().map(AllocatorBuilder::Tcp).collect(), Box::new(guard)))
    }

    fn timed_out(&self) -> JobError {
        Self::error(format!(
            "process {} of {}: not every process connected within {} s",
            self.process,
            self.processes,
            self.connect_timeout.as_secs()
        ))
    }
}

enum SocketError {
    TimedOut,
    Io(std::io::Error),
}

/// One socket per other process, in process order (`None` at `me`), as timely's own
/// `create_sockets` makes them (the same handshake: a connecting process sends its index as a
/// big-endian u64), but retrying every 20 ms until `timeout`.
fn connect_sockets(addresses: &[String], me: usize, timeout: Duration) -> Result<Vec<Option<TcpStream>>, SocketError> {
    const RETRY: Duration = Duration::from_millis(20);
    let deadline = Instant::now() + timeout;
    let io = SocketError::Io;
    // Listen first, so that the processes after this one can connect while it connects.
    let listener = TcpListener::bind(&addresses[me]).map_err(io)?;
    listener.set_nonblocking(true).map_err(io)?;
    let mut sockets: Vec<Option<TcpStream>> = (0..addresses.len()).map(|_| None).collect();
    for (index, address) in addresses.iter().enumerate().take(me) {
        let mut stream = loop {
            match TcpStream::connect(address) {
                Ok(stream) => break stream,
                Err(_) if Instant::now() < deadline => std::thread::sleep(RETRY),
                Err(_) => return Err(SocketError::TimedOut),
            }
        };
        stream.set_nodelay(true).map_err(io)?;
        stream.write_all(&(me as u64).to_be_bytes()).map_err(io)?;
        sockets[index] = Some(stream);
    }
    let mut awaited = addresses.len() - me - 1;
    while awaited > 0 {
        match listener.accept() {
            Ok((mut stream, _)) => {
                stream.set_nonblocking(false).map_err(io)?;
                stream.set_nodelay(true).map_err(io)?;
                let mut index = [0u8; 8];
                stream.read_exact(&mut index).map_err(io)?;
                let index = u64::from_be_bytes(index) as usize;
                match sockets.get_mut(index) {
                    Some(slot @ None) if index > me => *slot = Some(stream),
                    _ => {
                        return Err(SocketError::Io(std::io::Error::other(format!(
                            "a peer announced itself as process {index}"
                        ))));
                    }
                }
                awaited -= 1;
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                if Instant::now() >= deadline {
                    return Err(SocketError::TimedOut);
                }
                std::thread::sleep(RETRY);
            }
            Err(e) => return Err(io(e)),
        }
    }
    Ok(sockets)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hostfile(text: &str) -> (tempfile::TempDir, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("hosts");
        std::fs::write(&file, text).unwrap();
        (dir, file)
    }

    #[test]
    fn hostfiles_are_read_and_checked_by_line() {
        let (_d, file) = hostfile("# job 7\n127.0.0.1:4100\n\n127.0.0.1:4101\nnode3:4100\n");
        let cluster = Cluster { processes: 2, process: 1, hostfile: Some(file.clone()), ..Cluster::default() };
        assert_eq!(cluster.addresses().unwrap(), vec!["127.0.0.1:4100", "127.0.0.1:4101"]);
        let three = Cluster { processes: 4, ..cluster.clone() };
        assert_eq!(
            three.addresses().unwrap_err().to_string(),
            format!("{}: 3 addresses for 4 processes", file.display())
        );
        let (_d, bad) = hostfile("127.0.0.1:4100\nnode2\n");
        let err = Cluster { hostfile: Some(bad.clone()), ..cluster.clone() }.addresses().unwrap_err();
        assert_eq!(err.to_string(), format!("{}:2: 'node2' is not host:port", bad.display()));
        let none = Cluster { hostfile: None, ..cluster.clone() };
        assert!(none.addresses().unwrap_err().to_string().contains("need --hostfile"));
        let outside = Cluster { process: 2, ..cluster };
        assert!(outside.config().unwrap_err().to_string().contains("not below"));
    }

    #[test]
    fn a_missing_peer_is_a_timeout_not_a_hang() {
        // Process 1 of 2 waits for process 0, which never starts.
        let (_d, file) = hostfile("127.0.0.1:1\n127.0.0.1:0\n");
        let cluster = Cluster {
            processes: 2,
            process: 1,
            hostfile: Some(file),
            connect_timeout: Duration::from_millis(300),
            ..Cluster::default()
        };
        let err = cluster.connect().err().unwrap().to_string();
        assert!(err.contains("not every process connected within"), "{err}");
    }
}
