//! Wire types and service names shared over iceoryx2
