//! Workers and processes of a job, mapped onto timely's communication: one process with
//! `threads` workers, or `processes` processes that find each other through a hostfile (one
//! `host:port` per line, process `i` listens on line `i`).
use std::path::PathBuf;
use std::time::Duration;

use timely::CommunicationConfig;
use timely::communication::AllocatorBuilder;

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

    /// libtorch threads per worker, so that the workers of all the job's processes on this
    /// host share its cores instead of oversubscribing them.
    pub fn torch_threads(&self) -> usize {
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
        coseg_nn::Runtime::threads_per_worker(self.threads * here)
    }

    /// Connects the processes (with a timeout) and returns timely's allocators.
    pub(crate) fn connect(&self) -> Result<Communication, JobError> {
        let config = self.config()?;
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let _ = tx.send(config.try_build());
        });
        match rx.recv_timeout(self.connect_timeout) {
            Ok(Ok(communication)) => Ok(communication),
            Ok(Err(message)) => Err(Self::error(message)),
            Err(_) => Err(Self::error(format!(
                "process {} of {}: not every process connected within {} s",
                self.process,
                self.processes,
                self.connect_timeout.as_secs()
            ))),
        }
    }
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
