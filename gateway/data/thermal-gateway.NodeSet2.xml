<?xml version='1.0' encoding='utf-8'?>
<UANodeSet xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xmlns:uax="http://opcfoundation.org/UA/2008/02/Types.xsd" xmlns:xsd="http://www.w3.org/2001/XMLSchema" xmlns="http://opcfoundation.org/UA/2011/03/UANodeSet.xsd">
  <NamespaceUris>
    <Uri>urn:thermal-gateway:plant</Uri>
  </NamespaceUris>
  <Aliases>
    <Alias Alias="Boolean">i=1</Alias>
    <Alias Alias="UInt16">i=5</Alias>
    <Alias Alias="UInt32">i=7</Alias>
    <Alias Alias="Double">i=11</Alias>
    <Alias Alias="String">i=12</Alias>
    <Alias Alias="Organizes">i=35</Alias>
    <Alias Alias="HasModellingRule">i=37</Alias>
    <Alias Alias="HasTypeDefinition">i=40</Alias>
    <Alias Alias="HasSubtype">i=45</Alias>
    <Alias Alias="HasProperty">i=46</Alias>
    <Alias Alias="HasComponent">i=47</Alias>
    <Alias Alias="Argument">i=296</Alias>
  </Aliases>
  <UAObject NodeId="ns=1;s=ThermalGateway" BrowseName="1:ThermalGateway" ParentNodeId="i=85">
    <DisplayName>ThermalGateway</DisplayName>
    <Description>thermal presence gateway (supplementary, non-certified sensor)</Description>
    <References>
      <Reference ReferenceType="Organizes" IsForward="false">i=85</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=58</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Identification</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cameras</Reference>
    </References>
  </UAObject>
  <UAObject NodeId="ns=1;s=ThermalGateway.Identification" BrowseName="1:Identification" ParentNodeId="ns=1;s=ThermalGateway">
    <DisplayName>Identification</DisplayName>
    <Description>device identification (OPC 10000-100 names)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=58</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Identification.Manufacturer</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Identification.Model</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Identification.ProductCode</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Identification.SerialNumber</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Identification.SoftwareRevision</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Identification.HardwareRevision</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Identification.GatewayId</Reference>
    </References>
  </UAObject>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Identification.Manufacturer" BrowseName="1:Manufacturer" ParentNodeId="ns=1;s=ThermalGateway.Identification" DataType="String">
    <DisplayName>Manufacturer</DisplayName>
    <Description>OPC 10000-100 Manufacturer</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Identification</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Identification.Model" BrowseName="1:Model" ParentNodeId="ns=1;s=ThermalGateway.Identification" DataType="String">
    <DisplayName>Model</DisplayName>
    <Description>OPC 10000-100 Model</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Identification</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Identification.ProductCode" BrowseName="1:ProductCode" ParentNodeId="ns=1;s=ThermalGateway.Identification" DataType="String">
    <DisplayName>ProductCode</DisplayName>
    <Description>OPC 10000-100 ProductCode</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Identification</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Identification.SerialNumber" BrowseName="1:SerialNumber" ParentNodeId="ns=1;s=ThermalGateway.Identification" DataType="String">
    <DisplayName>SerialNumber</DisplayName>
    <Description>OPC 10000-100 SerialNumber (canopen.serial_number or the machine id)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Identification</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Identification.SoftwareRevision" BrowseName="1:SoftwareRevision" ParentNodeId="ns=1;s=ThermalGateway.Identification" DataType="String">
    <DisplayName>SoftwareRevision</DisplayName>
    <Description>OPC 10000-100 SoftwareRevision (the gateway's version)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Identification</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Identification.HardwareRevision" BrowseName="1:HardwareRevision" ParentNodeId="ns=1;s=ThermalGateway.Identification" DataType="String">
    <DisplayName>HardwareRevision</DisplayName>
    <Description>OPC 10000-100 HardwareRevision</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Identification</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Identification.GatewayId" BrowseName="1:GatewayId" ParentNodeId="ns=1;s=ThermalGateway.Identification" DataType="String">
    <DisplayName>GatewayId</DisplayName>
    <Description>the id in MQTT topics (mqtt.gateway_id or from the serial)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Identification</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAObject NodeId="ns=1;s=ThermalGateway.Cells" BrowseName="1:Cells" ParentNodeId="ns=1;s=ThermalGateway">
    <DisplayName>Cells</DisplayName>
    <Description>the cells this gateway supervises</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=61</Reference>
      <Reference ReferenceType="Organizes">ns=1;s=ThermalGateway.Cells.cell1</Reference>
    </References>
  </UAObject>
  <UAObject NodeId="ns=1;s=ThermalGateway.Cells.cell1" BrowseName="1:cell1" ParentNodeId="ns=1;s=ThermalGateway.Cells">
    <DisplayName>cell1</DisplayName>
    <Description>one supervised cell</Description>
    <References>
      <Reference ReferenceType="Organizes" IsForward="false">ns=1;s=ThermalGateway.Cells</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=58</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.State</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.StateName</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Reason</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Counter</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.People</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Flags</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.FlagNames</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.FrameAgeMs</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.ProfileCrc</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.TeachCrc</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.ActiveZoneSet</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.ZoneClearBits</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.FaultBits</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.FaultNames</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Faults</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Reset</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.SelectZoneSet</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.RequestFfc</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.StartTeachIn</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.CancelTeachIn</Reference>
    </References>
  </UAObject>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.State" BrowseName="1:State" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1" DataType="UInt16">
    <DisplayName>State</DisplayName>
    <Description>safety state: 0 = STOP, 1 = SLOW, 2 = RUN (Modbus input register 0)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.StateName" BrowseName="1:StateName" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1" DataType="String">
    <DisplayName>StateName</DisplayName>
    <Description>STOP, SLOW or RUN</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Reason" BrowseName="1:Reason" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1" DataType="String">
    <DisplayName>Reason</DisplayName>
    <Description>why the state is what it is</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Counter" BrowseName="1:Counter" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1" DataType="UInt16">
    <DisplayName>Counter</DisplayName>
    <Description>telegram sequence counter (register 3): changes with every telegram</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.People" BrowseName="1:People" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1" DataType="UInt16">
    <DisplayName>People</DisplayName>
    <Description>people counted in all zones</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Flags" BrowseName="1:Flags" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1" DataType="UInt16">
    <DisplayName>Flags</DisplayName>
    <Description>register 5 flags</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.FlagNames" BrowseName="1:FlagNames" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1" ValueRank="1" ArrayDimensions="0" DataType="String">
    <DisplayName>FlagNames</DisplayName>
    <Description>names of the flags set</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.FrameAgeMs" BrowseName="1:FrameAgeMs" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1" DataType="UInt16">
    <DisplayName>FrameAgeMs</DisplayName>
    <Description>age of the frame behind the telegram, ms</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.ProfileCrc" BrowseName="1:ProfileCrc" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1" DataType="UInt32">
    <DisplayName>ProfileCrc</DisplayName>
    <Description>configuration identity (registers 8-9): profile CRC combined with the teach-in</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.TeachCrc" BrowseName="1:TeachCrc" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1" DataType="UInt32">
    <DisplayName>TeachCrc</DisplayName>
    <Description>CRC-32 of the taught cell model in use, 0 = none (registers 28-29)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.ActiveZoneSet" BrowseName="1:ActiveZoneSet" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1" DataType="UInt16">
    <DisplayName>ActiveZoneSet</DisplayName>
    <Description>the zone set the safety logic uses now (register 30)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.ZoneClearBits" BrowseName="1:ZoneClearBits" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1" DataType="UInt16">
    <DisplayName>ZoneClearBits</DisplayName>
    <Description>bit i = zone i clear (register 1)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.FaultBits" BrowseName="1:FaultBits" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1" DataType="UInt16">
    <DisplayName>FaultBits</DisplayName>
    <Description>fault bits (register 2), 0 = none</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.FaultNames" BrowseName="1:FaultNames" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1" ValueRank="1" ArrayDimensions="0" DataType="String">
    <DisplayName>FaultNames</DisplayName>
    <Description>names of the active faults</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAObject NodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults" BrowseName="1:Faults" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1">
    <DisplayName>Faults</DisplayName>
    <Description>one Boolean per fault bit</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=58</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Faults.NO_FRAME</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Faults.FROZEN_STREAM</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Faults.INVALID_FRAME</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Faults.FFC_BLIND</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Faults.DETECTOR_ERROR</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Faults.PLC_LIFESIGN_LOST</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Faults.CONFIG_ERROR</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Faults.CAMERA_TAMPERED</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Faults.CAN_HEARTBEAT_LOST</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Faults.CAMERA_LOST</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Faults.CAMERA_OVERHEAT</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Faults.TEACH_REQUIRED</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Faults.SCENE_SHIFT</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Faults.RPDO_TIMEOUT</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Faults.SHUTDOWN</Reference>
    </References>
  </UAObject>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults.NO_FRAME" BrowseName="1:NO_FRAME" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults" DataType="Boolean">
    <DisplayName>NO_FRAME</DisplayName>
    <Description>bit 0: no frame</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Faults</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults.FROZEN_STREAM" BrowseName="1:FROZEN_STREAM" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults" DataType="Boolean">
    <DisplayName>FROZEN_STREAM</DisplayName>
    <Description>bit 1: frozen stream</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Faults</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults.INVALID_FRAME" BrowseName="1:INVALID_FRAME" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults" DataType="Boolean">
    <DisplayName>INVALID_FRAME</DisplayName>
    <Description>bit 2: invalid frame</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Faults</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults.FFC_BLIND" BrowseName="1:FFC_BLIND" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults" DataType="Boolean">
    <DisplayName>FFC_BLIND</DisplayName>
    <Description>bit 3: FFC blind time</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Faults</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults.DETECTOR_ERROR" BrowseName="1:DETECTOR_ERROR" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults" DataType="Boolean">
    <DisplayName>DETECTOR_ERROR</DisplayName>
    <Description>bit 4: detector error</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Faults</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults.PLC_LIFESIGN_LOST" BrowseName="1:PLC_LIFESIGN_LOST" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults" DataType="Boolean">
    <DisplayName>PLC_LIFESIGN_LOST</DisplayName>
    <Description>bit 5: PLC life-sign lost</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Faults</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults.CONFIG_ERROR" BrowseName="1:CONFIG_ERROR" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults" DataType="Boolean">
    <DisplayName>CONFIG_ERROR</DisplayName>
    <Description>bit 6: configuration error</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Faults</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults.CAMERA_TAMPERED" BrowseName="1:CAMERA_TAMPERED" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults" DataType="Boolean">
    <DisplayName>CAMERA_TAMPERED</DisplayName>
    <Description>bit 7: camera masked or blinded</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Faults</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults.CAN_HEARTBEAT_LOST" BrowseName="1:CAN_HEARTBEAT_LOST" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults" DataType="Boolean">
    <DisplayName>CAN_HEARTBEAT_LOST</DisplayName>
    <Description>bit 8: controller heartbeat lost</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Faults</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults.CAMERA_LOST" BrowseName="1:CAMERA_LOST" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults" DataType="Boolean">
    <DisplayName>CAMERA_LOST</DisplayName>
    <Description>bit 9: camera lost</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Faults</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults.CAMERA_OVERHEAT" BrowseName="1:CAMERA_OVERHEAT" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults" DataType="Boolean">
    <DisplayName>CAMERA_OVERHEAT</DisplayName>
    <Description>bit 10: camera overheat</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Faults</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults.TEACH_REQUIRED" BrowseName="1:TEACH_REQUIRED" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults" DataType="Boolean">
    <DisplayName>TEACH_REQUIRED</DisplayName>
    <Description>bit 11: teach-in required</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Faults</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults.SCENE_SHIFT" BrowseName="1:SCENE_SHIFT" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults" DataType="Boolean">
    <DisplayName>SCENE_SHIFT</DisplayName>
    <Description>bit 12: scene shift</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Faults</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults.RPDO_TIMEOUT" BrowseName="1:RPDO_TIMEOUT" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults" DataType="Boolean">
    <DisplayName>RPDO_TIMEOUT</DisplayName>
    <Description>bit 13: RPDO timeout</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Faults</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults.SHUTDOWN" BrowseName="1:SHUTDOWN" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Faults" DataType="Boolean">
    <DisplayName>SHUTDOWN</DisplayName>
    <Description>bit 15: shutting down</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Faults</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAObject NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones" BrowseName="1:Zones" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1">
    <DisplayName>Zones</DisplayName>
    <Description>zone slots of the active set, in the order of the zone-clear bits</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=58</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone00</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone01</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone02</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone03</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone04</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone05</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone06</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone07</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone08</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone09</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone10</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone11</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone12</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone13</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone14</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone15</Reference>
    </References>
  </UAObject>
  <UAObject NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone00" BrowseName="1:Zone00" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones">
    <DisplayName>Zone00</DisplayName>
    <Description>zone 0</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=58</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone00.Name</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone00.Role</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone00.Clear</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone00.People</Reference>
    </References>
  </UAObject>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone00.Name" BrowseName="1:Name" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone00" DataType="String">
    <DisplayName>Name</DisplayName>
    <Description>zone name in the active set ('' = slot unused)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone00</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone00.Role" BrowseName="1:Role" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone00" DataType="String">
    <DisplayName>Role</DisplayName>
    <Description>protective, warning or monitor</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone00</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone00.Clear" BrowseName="1:Clear" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone00" DataType="Boolean">
    <DisplayName>Clear</DisplayName>
    <Description>the zone is clear (false = occupied or unknown)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone00</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone00.People" BrowseName="1:People" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone00" DataType="UInt16">
    <DisplayName>People</DisplayName>
    <Description>people counted in the zone</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone00</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAObject NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone01" BrowseName="1:Zone01" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones">
    <DisplayName>Zone01</DisplayName>
    <Description>zone 1</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=58</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone01.Name</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone01.Role</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone01.Clear</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone01.People</Reference>
    </References>
  </UAObject>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone01.Name" BrowseName="1:Name" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone01" DataType="String">
    <DisplayName>Name</DisplayName>
    <Description>zone name in the active set ('' = slot unused)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone01</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone01.Role" BrowseName="1:Role" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone01" DataType="String">
    <DisplayName>Role</DisplayName>
    <Description>protective, warning or monitor</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone01</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone01.Clear" BrowseName="1:Clear" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone01" DataType="Boolean">
    <DisplayName>Clear</DisplayName>
    <Description>the zone is clear (false = occupied or unknown)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone01</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone01.People" BrowseName="1:People" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone01" DataType="UInt16">
    <DisplayName>People</DisplayName>
    <Description>people counted in the zone</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone01</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAObject NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone02" BrowseName="1:Zone02" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones">
    <DisplayName>Zone02</DisplayName>
    <Description>zone 2</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=58</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone02.Name</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone02.Role</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone02.Clear</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone02.People</Reference>
    </References>
  </UAObject>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone02.Name" BrowseName="1:Name" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone02" DataType="String">
    <DisplayName>Name</DisplayName>
    <Description>zone name in the active set ('' = slot unused)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone02</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone02.Role" BrowseName="1:Role" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone02" DataType="String">
    <DisplayName>Role</DisplayName>
    <Description>protective, warning or monitor</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone02</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone02.Clear" BrowseName="1:Clear" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone02" DataType="Boolean">
    <DisplayName>Clear</DisplayName>
    <Description>the zone is clear (false = occupied or unknown)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone02</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone02.People" BrowseName="1:People" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone02" DataType="UInt16">
    <DisplayName>People</DisplayName>
    <Description>people counted in the zone</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone02</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAObject NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone03" BrowseName="1:Zone03" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones">
    <DisplayName>Zone03</DisplayName>
    <Description>zone 3</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=58</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone03.Name</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone03.Role</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone03.Clear</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone03.People</Reference>
    </References>
  </UAObject>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone03.Name" BrowseName="1:Name" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone03" DataType="String">
    <DisplayName>Name</DisplayName>
    <Description>zone name in the active set ('' = slot unused)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone03</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone03.Role" BrowseName="1:Role" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone03" DataType="String">
    <DisplayName>Role</DisplayName>
    <Description>protective, warning or monitor</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone03</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone03.Clear" BrowseName="1:Clear" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone03" DataType="Boolean">
    <DisplayName>Clear</DisplayName>
    <Description>the zone is clear (false = occupied or unknown)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone03</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone03.People" BrowseName="1:People" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone03" DataType="UInt16">
    <DisplayName>People</DisplayName>
    <Description>people counted in the zone</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone03</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAObject NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone04" BrowseName="1:Zone04" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones">
    <DisplayName>Zone04</DisplayName>
    <Description>zone 4</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=58</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone04.Name</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone04.Role</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone04.Clear</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone04.People</Reference>
    </References>
  </UAObject>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone04.Name" BrowseName="1:Name" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone04" DataType="String">
    <DisplayName>Name</DisplayName>
    <Description>zone name in the active set ('' = slot unused)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone04</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone04.Role" BrowseName="1:Role" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone04" DataType="String">
    <DisplayName>Role</DisplayName>
    <Description>protective, warning or monitor</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone04</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone04.Clear" BrowseName="1:Clear" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone04" DataType="Boolean">
    <DisplayName>Clear</DisplayName>
    <Description>the zone is clear (false = occupied or unknown)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone04</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone04.People" BrowseName="1:People" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone04" DataType="UInt16">
    <DisplayName>People</DisplayName>
    <Description>people counted in the zone</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone04</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAObject NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone05" BrowseName="1:Zone05" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones">
    <DisplayName>Zone05</DisplayName>
    <Description>zone 5</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=58</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone05.Name</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone05.Role</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone05.Clear</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone05.People</Reference>
    </References>
  </UAObject>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone05.Name" BrowseName="1:Name" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone05" DataType="String">
    <DisplayName>Name</DisplayName>
    <Description>zone name in the active set ('' = slot unused)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone05</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone05.Role" BrowseName="1:Role" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone05" DataType="String">
    <DisplayName>Role</DisplayName>
    <Description>protective, warning or monitor</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone05</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone05.Clear" BrowseName="1:Clear" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone05" DataType="Boolean">
    <DisplayName>Clear</DisplayName>
    <Description>the zone is clear (false = occupied or unknown)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone05</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone05.People" BrowseName="1:People" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone05" DataType="UInt16">
    <DisplayName>People</DisplayName>
    <Description>people counted in the zone</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone05</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAObject NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone06" BrowseName="1:Zone06" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones">
    <DisplayName>Zone06</DisplayName>
    <Description>zone 6</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=58</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone06.Name</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone06.Role</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone06.Clear</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone06.People</Reference>
    </References>
  </UAObject>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone06.Name" BrowseName="1:Name" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone06" DataType="String">
    <DisplayName>Name</DisplayName>
    <Description>zone name in the active set ('' = slot unused)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone06</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone06.Role" BrowseName="1:Role" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone06" DataType="String">
    <DisplayName>Role</DisplayName>
    <Description>protective, warning or monitor</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone06</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone06.Clear" BrowseName="1:Clear" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone06" DataType="Boolean">
    <DisplayName>Clear</DisplayName>
    <Description>the zone is clear (false = occupied or unknown)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone06</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone06.People" BrowseName="1:People" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone06" DataType="UInt16">
    <DisplayName>People</DisplayName>
    <Description>people counted in the zone</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone06</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAObject NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone07" BrowseName="1:Zone07" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones">
    <DisplayName>Zone07</DisplayName>
    <Description>zone 7</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=58</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone07.Name</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone07.Role</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone07.Clear</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone07.People</Reference>
    </References>
  </UAObject>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone07.Name" BrowseName="1:Name" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone07" DataType="String">
    <DisplayName>Name</DisplayName>
    <Description>zone name in the active set ('' = slot unused)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone07</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone07.Role" BrowseName="1:Role" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone07" DataType="String">
    <DisplayName>Role</DisplayName>
    <Description>protective, warning or monitor</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone07</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone07.Clear" BrowseName="1:Clear" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone07" DataType="Boolean">
    <DisplayName>Clear</DisplayName>
    <Description>the zone is clear (false = occupied or unknown)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone07</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone07.People" BrowseName="1:People" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone07" DataType="UInt16">
    <DisplayName>People</DisplayName>
    <Description>people counted in the zone</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone07</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAObject NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone08" BrowseName="1:Zone08" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones">
    <DisplayName>Zone08</DisplayName>
    <Description>zone 8</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=58</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone08.Name</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone08.Role</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone08.Clear</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone08.People</Reference>
    </References>
  </UAObject>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone08.Name" BrowseName="1:Name" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone08" DataType="String">
    <DisplayName>Name</DisplayName>
    <Description>zone name in the active set ('' = slot unused)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone08</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone08.Role" BrowseName="1:Role" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone08" DataType="String">
    <DisplayName>Role</DisplayName>
    <Description>protective, warning or monitor</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone08</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone08.Clear" BrowseName="1:Clear" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone08" DataType="Boolean">
    <DisplayName>Clear</DisplayName>
    <Description>the zone is clear (false = occupied or unknown)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone08</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone08.People" BrowseName="1:People" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone08" DataType="UInt16">
    <DisplayName>People</DisplayName>
    <Description>people counted in the zone</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone08</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAObject NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone09" BrowseName="1:Zone09" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones">
    <DisplayName>Zone09</DisplayName>
    <Description>zone 9</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=58</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone09.Name</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone09.Role</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone09.Clear</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone09.People</Reference>
    </References>
  </UAObject>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone09.Name" BrowseName="1:Name" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone09" DataType="String">
    <DisplayName>Name</DisplayName>
    <Description>zone name in the active set ('' = slot unused)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone09</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone09.Role" BrowseName="1:Role" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone09" DataType="String">
    <DisplayName>Role</DisplayName>
    <Description>protective, warning or monitor</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone09</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone09.Clear" BrowseName="1:Clear" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone09" DataType="Boolean">
    <DisplayName>Clear</DisplayName>
    <Description>the zone is clear (false = occupied or unknown)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone09</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone09.People" BrowseName="1:People" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone09" DataType="UInt16">
    <DisplayName>People</DisplayName>
    <Description>people counted in the zone</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone09</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAObject NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone10" BrowseName="1:Zone10" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones">
    <DisplayName>Zone10</DisplayName>
    <Description>zone 10</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=58</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone10.Name</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone10.Role</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone10.Clear</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone10.People</Reference>
    </References>
  </UAObject>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone10.Name" BrowseName="1:Name" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone10" DataType="String">
    <DisplayName>Name</DisplayName>
    <Description>zone name in the active set ('' = slot unused)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone10</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone10.Role" BrowseName="1:Role" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone10" DataType="String">
    <DisplayName>Role</DisplayName>
    <Description>protective, warning or monitor</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone10</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone10.Clear" BrowseName="1:Clear" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone10" DataType="Boolean">
    <DisplayName>Clear</DisplayName>
    <Description>the zone is clear (false = occupied or unknown)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone10</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone10.People" BrowseName="1:People" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone10" DataType="UInt16">
    <DisplayName>People</DisplayName>
    <Description>people counted in the zone</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone10</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAObject NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone11" BrowseName="1:Zone11" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones">
    <DisplayName>Zone11</DisplayName>
    <Description>zone 11</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=58</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone11.Name</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone11.Role</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone11.Clear</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone11.People</Reference>
    </References>
  </UAObject>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone11.Name" BrowseName="1:Name" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone11" DataType="String">
    <DisplayName>Name</DisplayName>
    <Description>zone name in the active set ('' = slot unused)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone11</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone11.Role" BrowseName="1:Role" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone11" DataType="String">
    <DisplayName>Role</DisplayName>
    <Description>protective, warning or monitor</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone11</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone11.Clear" BrowseName="1:Clear" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone11" DataType="Boolean">
    <DisplayName>Clear</DisplayName>
    <Description>the zone is clear (false = occupied or unknown)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone11</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone11.People" BrowseName="1:People" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone11" DataType="UInt16">
    <DisplayName>People</DisplayName>
    <Description>people counted in the zone</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone11</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAObject NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone12" BrowseName="1:Zone12" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones">
    <DisplayName>Zone12</DisplayName>
    <Description>zone 12</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=58</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone12.Name</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone12.Role</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone12.Clear</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone12.People</Reference>
    </References>
  </UAObject>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone12.Name" BrowseName="1:Name" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone12" DataType="String">
    <DisplayName>Name</DisplayName>
    <Description>zone name in the active set ('' = slot unused)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone12</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone12.Role" BrowseName="1:Role" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone12" DataType="String">
    <DisplayName>Role</DisplayName>
    <Description>protective, warning or monitor</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone12</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone12.Clear" BrowseName="1:Clear" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone12" DataType="Boolean">
    <DisplayName>Clear</DisplayName>
    <Description>the zone is clear (false = occupied or unknown)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone12</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone12.People" BrowseName="1:People" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone12" DataType="UInt16">
    <DisplayName>People</DisplayName>
    <Description>people counted in the zone</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone12</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAObject NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone13" BrowseName="1:Zone13" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones">
    <DisplayName>Zone13</DisplayName>
    <Description>zone 13</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=58</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone13.Name</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone13.Role</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone13.Clear</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone13.People</Reference>
    </References>
  </UAObject>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone13.Name" BrowseName="1:Name" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone13" DataType="String">
    <DisplayName>Name</DisplayName>
    <Description>zone name in the active set ('' = slot unused)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone13</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone13.Role" BrowseName="1:Role" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone13" DataType="String">
    <DisplayName>Role</DisplayName>
    <Description>protective, warning or monitor</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone13</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone13.Clear" BrowseName="1:Clear" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone13" DataType="Boolean">
    <DisplayName>Clear</DisplayName>
    <Description>the zone is clear (false = occupied or unknown)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone13</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone13.People" BrowseName="1:People" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone13" DataType="UInt16">
    <DisplayName>People</DisplayName>
    <Description>people counted in the zone</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone13</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAObject NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone14" BrowseName="1:Zone14" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones">
    <DisplayName>Zone14</DisplayName>
    <Description>zone 14</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=58</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone14.Name</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone14.Role</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone14.Clear</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone14.People</Reference>
    </References>
  </UAObject>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone14.Name" BrowseName="1:Name" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone14" DataType="String">
    <DisplayName>Name</DisplayName>
    <Description>zone name in the active set ('' = slot unused)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone14</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone14.Role" BrowseName="1:Role" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone14" DataType="String">
    <DisplayName>Role</DisplayName>
    <Description>protective, warning or monitor</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone14</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone14.Clear" BrowseName="1:Clear" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone14" DataType="Boolean">
    <DisplayName>Clear</DisplayName>
    <Description>the zone is clear (false = occupied or unknown)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone14</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone14.People" BrowseName="1:People" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone14" DataType="UInt16">
    <DisplayName>People</DisplayName>
    <Description>people counted in the zone</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone14</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAObject NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone15" BrowseName="1:Zone15" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones">
    <DisplayName>Zone15</DisplayName>
    <Description>zone 15</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=58</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone15.Name</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone15.Role</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone15.Clear</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone15.People</Reference>
    </References>
  </UAObject>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone15.Name" BrowseName="1:Name" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone15" DataType="String">
    <DisplayName>Name</DisplayName>
    <Description>zone name in the active set ('' = slot unused)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone15</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone15.Role" BrowseName="1:Role" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone15" DataType="String">
    <DisplayName>Role</DisplayName>
    <Description>protective, warning or monitor</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone15</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone15.Clear" BrowseName="1:Clear" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone15" DataType="Boolean">
    <DisplayName>Clear</DisplayName>
    <Description>the zone is clear (false = occupied or unknown)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone15</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone15.People" BrowseName="1:People" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone15" DataType="UInt16">
    <DisplayName>People</DisplayName>
    <Description>people counted in the zone</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Zones.Zone15</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAObject NodeId="ns=1;s=ThermalGateway.Cameras" BrowseName="1:Cameras" ParentNodeId="ns=1;s=ThermalGateway">
    <DisplayName>Cameras</DisplayName>
    <Description>the cameras this gateway reads</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=61</Reference>
      <Reference ReferenceType="Organizes">ns=1;s=ThermalGateway.Cameras.camera1</Reference>
    </References>
  </UAObject>
  <UAObject NodeId="ns=1;s=ThermalGateway.Cameras.camera1" BrowseName="1:camera1" ParentNodeId="ns=1;s=ThermalGateway.Cameras">
    <DisplayName>camera1</DisplayName>
    <Description>one camera: its stream health</Description>
    <References>
      <Reference ReferenceType="Organizes" IsForward="false">ns=1;s=ThermalGateway.Cameras</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=58</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cameras.camera1.Health</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cameras.camera1.FrameAgeMs</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cameras.camera1.FrameRate</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cameras.camera1.Frames</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cameras.camera1.Dropped</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cameras.camera1.Ready</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cameras.camera1.Serial</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cameras.camera1.Faults</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cameras.camera1.Cells</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cameras.camera1.RequestFfc</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cameras.camera1.StartTeachIn</Reference>
      <Reference ReferenceType="HasComponent">ns=1;s=ThermalGateway.Cameras.camera1.CancelTeachIn</Reference>
    </References>
  </UAObject>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cameras.camera1.Health" BrowseName="1:Health" ParentNodeId="ns=1;s=ThermalGateway.Cameras.camera1" DataType="String">
    <DisplayName>Health</DisplayName>
    <Description>ok, ffc (flat-field correction) or fault</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cameras.camera1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cameras.camera1.FrameAgeMs" BrowseName="1:FrameAgeMs" ParentNodeId="ns=1;s=ThermalGateway.Cameras.camera1" DataType="UInt16">
    <DisplayName>FrameAgeMs</DisplayName>
    <Description>age of the newest frame, ms (sampled once a second)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cameras.camera1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cameras.camera1.FrameRate" BrowseName="1:FrameRate" ParentNodeId="ns=1;s=ThermalGateway.Cameras.camera1" DataType="Double">
    <DisplayName>FrameRate</DisplayName>
    <Description>frames per second processed from this camera</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cameras.camera1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cameras.camera1.Frames" BrowseName="1:Frames" ParentNodeId="ns=1;s=ThermalGateway.Cameras.camera1" DataType="UInt32">
    <DisplayName>Frames</DisplayName>
    <Description>frames processed since start</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cameras.camera1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cameras.camera1.Dropped" BrowseName="1:Dropped" ParentNodeId="ns=1;s=ThermalGateway.Cameras.camera1" DataType="UInt32">
    <DisplayName>Dropped</DisplayName>
    <Description>frames the frame loop never took (the newest won)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cameras.camera1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cameras.camera1.Ready" BrowseName="1:Ready" ParentNodeId="ns=1;s=ThermalGateway.Cameras.camera1" DataType="Boolean">
    <DisplayName>Ready</DisplayName>
    <Description>its detector has warmed up</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cameras.camera1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cameras.camera1.Serial" BrowseName="1:Serial" ParentNodeId="ns=1;s=ThermalGateway.Cameras.camera1" DataType="String">
    <DisplayName>Serial</DisplayName>
    <Description>the board's serial number ('' = unknown)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cameras.camera1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cameras.camera1.Faults" BrowseName="1:Faults" ParentNodeId="ns=1;s=ThermalGateway.Cameras.camera1" ValueRank="1" ArrayDimensions="0" DataType="String">
    <DisplayName>Faults</DisplayName>
    <Description>active camera faults (a fault STOPs the cells it covers)</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cameras.camera1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;s=ThermalGateway.Cameras.camera1.Cells" BrowseName="1:Cells" ParentNodeId="ns=1;s=ThermalGateway.Cameras.camera1" ValueRank="1" ArrayDimensions="0" DataType="String">
    <DisplayName>Cells</DisplayName>
    <Description>the cells this camera covers</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cameras.camera1</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=63</Reference>
    </References>
  </UAVariable>
  <UAMethod NodeId="ns=1;s=ThermalGateway.Cells.cell1.Reset" BrowseName="1:Reset" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1">
    <DisplayName>Reset</DisplayName>
    <Description>Reset</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1</Reference>
      <Reference ReferenceType="HasProperty">ns=1;i=1</Reference>
    </References>
  </UAMethod>
  <UAVariable NodeId="ns=1;i=1" BrowseName="0:OutputArguments" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.Reset" ValueRank="0" DataType="Argument">
    <DisplayName>OutputArguments</DisplayName>
    <Description>OutputArguments</Description>
    <References>
      <Reference ReferenceType="HasProperty" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.Reset</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=68</Reference>
      <Reference ReferenceType="HasModellingRule">i=78</Reference>
    </References>
  </UAVariable>
  <UAMethod NodeId="ns=1;s=ThermalGateway.Cells.cell1.SelectZoneSet" BrowseName="1:SelectZoneSet" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1">
    <DisplayName>SelectZoneSet</DisplayName>
    <Description>SelectZoneSet</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1</Reference>
      <Reference ReferenceType="HasProperty">ns=1;i=2</Reference>
      <Reference ReferenceType="HasProperty">ns=1;i=3</Reference>
    </References>
  </UAMethod>
  <UAVariable NodeId="ns=1;i=2" BrowseName="0:InputArguments" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.SelectZoneSet" ValueRank="0" DataType="Argument">
    <DisplayName>InputArguments</DisplayName>
    <Description>InputArguments</Description>
    <References>
      <Reference ReferenceType="HasProperty" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.SelectZoneSet</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=68</Reference>
      <Reference ReferenceType="HasModellingRule">i=78</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;i=3" BrowseName="0:OutputArguments" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.SelectZoneSet" ValueRank="0" DataType="Argument">
    <DisplayName>OutputArguments</DisplayName>
    <Description>OutputArguments</Description>
    <References>
      <Reference ReferenceType="HasProperty" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.SelectZoneSet</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=68</Reference>
      <Reference ReferenceType="HasModellingRule">i=78</Reference>
    </References>
  </UAVariable>
  <UAMethod NodeId="ns=1;s=ThermalGateway.Cells.cell1.RequestFfc" BrowseName="1:RequestFfc" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1">
    <DisplayName>RequestFfc</DisplayName>
    <Description>RequestFfc</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1</Reference>
      <Reference ReferenceType="HasProperty">ns=1;i=4</Reference>
    </References>
  </UAMethod>
  <UAVariable NodeId="ns=1;i=4" BrowseName="0:OutputArguments" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.RequestFfc" ValueRank="0" DataType="Argument">
    <DisplayName>OutputArguments</DisplayName>
    <Description>OutputArguments</Description>
    <References>
      <Reference ReferenceType="HasProperty" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.RequestFfc</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=68</Reference>
      <Reference ReferenceType="HasModellingRule">i=78</Reference>
    </References>
  </UAVariable>
  <UAMethod NodeId="ns=1;s=ThermalGateway.Cells.cell1.StartTeachIn" BrowseName="1:StartTeachIn" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1">
    <DisplayName>StartTeachIn</DisplayName>
    <Description>StartTeachIn</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1</Reference>
      <Reference ReferenceType="HasProperty">ns=1;i=5</Reference>
      <Reference ReferenceType="HasProperty">ns=1;i=6</Reference>
    </References>
  </UAMethod>
  <UAVariable NodeId="ns=1;i=5" BrowseName="0:InputArguments" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.StartTeachIn" ValueRank="0" DataType="Argument">
    <DisplayName>InputArguments</DisplayName>
    <Description>InputArguments</Description>
    <References>
      <Reference ReferenceType="HasProperty" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.StartTeachIn</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=68</Reference>
      <Reference ReferenceType="HasModellingRule">i=78</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;i=6" BrowseName="0:OutputArguments" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.StartTeachIn" ValueRank="0" DataType="Argument">
    <DisplayName>OutputArguments</DisplayName>
    <Description>OutputArguments</Description>
    <References>
      <Reference ReferenceType="HasProperty" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.StartTeachIn</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=68</Reference>
      <Reference ReferenceType="HasModellingRule">i=78</Reference>
    </References>
  </UAVariable>
  <UAMethod NodeId="ns=1;s=ThermalGateway.Cells.cell1.CancelTeachIn" BrowseName="1:CancelTeachIn" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1">
    <DisplayName>CancelTeachIn</DisplayName>
    <Description>CancelTeachIn</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1</Reference>
      <Reference ReferenceType="HasProperty">ns=1;i=7</Reference>
    </References>
  </UAMethod>
  <UAVariable NodeId="ns=1;i=7" BrowseName="0:OutputArguments" ParentNodeId="ns=1;s=ThermalGateway.Cells.cell1.CancelTeachIn" ValueRank="0" DataType="Argument">
    <DisplayName>OutputArguments</DisplayName>
    <Description>OutputArguments</Description>
    <References>
      <Reference ReferenceType="HasProperty" IsForward="false">ns=1;s=ThermalGateway.Cells.cell1.CancelTeachIn</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=68</Reference>
      <Reference ReferenceType="HasModellingRule">i=78</Reference>
    </References>
  </UAVariable>
  <UAMethod NodeId="ns=1;s=ThermalGateway.Cameras.camera1.RequestFfc" BrowseName="1:RequestFfc" ParentNodeId="ns=1;s=ThermalGateway.Cameras.camera1">
    <DisplayName>RequestFfc</DisplayName>
    <Description>RequestFfc</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cameras.camera1</Reference>
      <Reference ReferenceType="HasProperty">ns=1;i=8</Reference>
    </References>
  </UAMethod>
  <UAVariable NodeId="ns=1;i=8" BrowseName="0:OutputArguments" ParentNodeId="ns=1;s=ThermalGateway.Cameras.camera1.RequestFfc" ValueRank="0" DataType="Argument">
    <DisplayName>OutputArguments</DisplayName>
    <Description>OutputArguments</Description>
    <References>
      <Reference ReferenceType="HasProperty" IsForward="false">ns=1;s=ThermalGateway.Cameras.camera1.RequestFfc</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=68</Reference>
      <Reference ReferenceType="HasModellingRule">i=78</Reference>
    </References>
  </UAVariable>
  <UAMethod NodeId="ns=1;s=ThermalGateway.Cameras.camera1.StartTeachIn" BrowseName="1:StartTeachIn" ParentNodeId="ns=1;s=ThermalGateway.Cameras.camera1">
    <DisplayName>StartTeachIn</DisplayName>
    <Description>StartTeachIn</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cameras.camera1</Reference>
      <Reference ReferenceType="HasProperty">ns=1;i=9</Reference>
      <Reference ReferenceType="HasProperty">ns=1;i=10</Reference>
    </References>
  </UAMethod>
  <UAVariable NodeId="ns=1;i=9" BrowseName="0:InputArguments" ParentNodeId="ns=1;s=ThermalGateway.Cameras.camera1.StartTeachIn" ValueRank="0" DataType="Argument">
    <DisplayName>InputArguments</DisplayName>
    <Description>InputArguments</Description>
    <References>
      <Reference ReferenceType="HasProperty" IsForward="false">ns=1;s=ThermalGateway.Cameras.camera1.StartTeachIn</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=68</Reference>
      <Reference ReferenceType="HasModellingRule">i=78</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;i=10" BrowseName="0:OutputArguments" ParentNodeId="ns=1;s=ThermalGateway.Cameras.camera1.StartTeachIn" ValueRank="0" DataType="Argument">
    <DisplayName>OutputArguments</DisplayName>
    <Description>OutputArguments</Description>
    <References>
      <Reference ReferenceType="HasProperty" IsForward="false">ns=1;s=ThermalGateway.Cameras.camera1.StartTeachIn</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=68</Reference>
      <Reference ReferenceType="HasModellingRule">i=78</Reference>
    </References>
  </UAVariable>
  <UAMethod NodeId="ns=1;s=ThermalGateway.Cameras.camera1.CancelTeachIn" BrowseName="1:CancelTeachIn" ParentNodeId="ns=1;s=ThermalGateway.Cameras.camera1">
    <DisplayName>CancelTeachIn</DisplayName>
    <Description>CancelTeachIn</Description>
    <References>
      <Reference ReferenceType="HasComponent" IsForward="false">ns=1;s=ThermalGateway.Cameras.camera1</Reference>
      <Reference ReferenceType="HasProperty">ns=1;i=11</Reference>
    </References>
  </UAMethod>
  <UAVariable NodeId="ns=1;i=11" BrowseName="0:OutputArguments" ParentNodeId="ns=1;s=ThermalGateway.Cameras.camera1.CancelTeachIn" ValueRank="0" DataType="Argument">
    <DisplayName>OutputArguments</DisplayName>
    <Description>OutputArguments</Description>
    <References>
      <Reference ReferenceType="HasProperty" IsForward="false">ns=1;s=ThermalGateway.Cameras.camera1.CancelTeachIn</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=68</Reference>
      <Reference ReferenceType="HasModellingRule">i=78</Reference>
    </References>
  </UAVariable>
  <UAObjectType NodeId="ns=1;i=12" BrowseName="1:ThermalGatewayEventType">
    <DisplayName>ThermalGatewayEventType</DisplayName>
    <Description>ThermalGatewayEventType</Description>
    <References>
      <Reference ReferenceType="HasSubtype" IsForward="false">i=2041</Reference>
      <Reference ReferenceType="HasProperty">ns=1;i=13</Reference>
      <Reference ReferenceType="HasProperty">ns=1;i=14</Reference>
      <Reference ReferenceType="HasProperty">ns=1;i=15</Reference>
    </References>
  </UAObjectType>
  <UAVariable NodeId="ns=1;i=13" BrowseName="1:Kind" ParentNodeId="ns=1;i=12" DataType="String">
    <DisplayName>Kind</DisplayName>
    <Description>Kind</Description>
    <References>
      <Reference ReferenceType="HasProperty" IsForward="false">ns=1;i=12</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=68</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;i=14" BrowseName="1:Cell" ParentNodeId="ns=1;i=12" DataType="String">
    <DisplayName>Cell</DisplayName>
    <Description>Cell</Description>
    <References>
      <Reference ReferenceType="HasProperty" IsForward="false">ns=1;i=12</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=68</Reference>
    </References>
  </UAVariable>
  <UAVariable NodeId="ns=1;i=15" BrowseName="1:Data" ParentNodeId="ns=1;i=12" DataType="String">
    <DisplayName>Data</DisplayName>
    <Description>Data</Description>
    <References>
      <Reference ReferenceType="HasProperty" IsForward="false">ns=1;i=12</Reference>
      <Reference ReferenceType="HasTypeDefinition">i=68</Reference>
    </References>
  </UAVariable>
</UANodeSet>
