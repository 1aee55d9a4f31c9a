"""The STS3032 servo bus: each servo's memory table, firmware and motor, and the half-duplex bus that answers the
host's packets."""
